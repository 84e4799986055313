# Global diagnostics of the turbulent flow at one step.
#
# Flow solver -> logger / report. Averages <.> are over the periodic box of side L = 2*pi.

# stamp = simulation time `time`; frame_id is unused ("").
std_msgs/Header header

# Flow iteration index n.
uint64 step

# Simulation time t_n [s].
float64 time

# Time step taken next, t_{n+1} - t_n [s].
float64 dt

# Kinetic energy per unit mass, E = <|u|^2> / 2 [m^2/s^2].
float64 energy

# Enstrophy, Omega = <|omega|^2> / 2 [1/s^2].
float64 enstrophy

# Root-mean-square velocity per component, sqrt(<|u|^2> / dimension) [m/s].
float64 u_rms

# Root-mean-square vorticity, sqrt(<|omega|^2>) [1/s].
float64 omega_rms

# Vorticity time scale tau_Omega = 1 / omega_rms [s].
float64 tau_omega

# Taylor microscale lambda = [sum_k k^2 E(k) / sum_k E(k)]^(-1/2) (paper, Sec. 3) [m].
float64 taylor_microscale

# Taylor-microscale Reynolds number R_lambda = u_rms * lambda / nu [1].
float64 reynolds_lambda

# Resolution of the dissipation scale, k_max * eta (k_max after 2/3 dealiasing,
# eta the Kolmogorov length) [1]; > 1 means well resolved.
float64 kmax_eta

# Energy injection rate by the forcing, epsilon_inj [m^2/s^3].
float64 injection_rate

# Shell wavenumbers k of the spectrum [1/m] (length K).
float64[] wavenumber

# Shell-summed energy spectrum E(k) [m^3/s^2] (length K, same shells as `wavenumber`),
# so that sum_k E(k) = energy.
float64[] energy_spectrum
