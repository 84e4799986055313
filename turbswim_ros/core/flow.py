"""``Flow``: the DNS behind the swimmers, one class for 2D and 3D.

A :class:`Flow` owns the grid (:mod:`.grid`), the equation of its dimension
(:data:`EQUATIONS`: :class:`~.flow2d.Vorticity2D` or
:class:`~.flow3d.Velocity3D`, each an :class:`~.time_stepping.Equation`
that builds its own forcing, :mod:`.forcing`), the time scheme
(:mod:`.time_stepping`: integrating-factor RK3 in 2D, exponential AB2 in 3D,
as in the paper) and the ``numpy.random.Generator`` the forcing draws from.
The flow asks the equation, never the dimension, what differs between 2D and
3D. Everything the swimmers need goes through :meth:`Flow.sample` (velocity
and vorticity at arbitrary positions) and :meth:`Flow.sampling_fields`.

Parameters. A flow section holds the keys of :data:`SHARED_PARAMETERS` and
those its equation declares (``Vorticity2D.PARAMETERS``: the band forcing;
``Velocity3D.PARAMETERS``: the constant-power forcing); the equation's
``DEFAULTS`` replace some shared defaults (the paper's 3D column).
:meth:`Flow.parameters` gives the declarations of one dimension and
:meth:`Flow.resolve_parameters` refuses a key of the other dimension, an
unknown key and ``length``: the box side is the constant
:data:`~.grid.BOX_LENGTH` = 2π.

Time step. :meth:`Flow.cfl_dt` returns the largest ``dt`` with
``dt · max_x |u| ≤ cfl · Δx`` and ``dt ≤ dt_max``, rounded *down* to the
ladder ``dt_max · 2^{-j/8}`` (``j = 0, 1, …``): the step then changes only
when the CFL limit crosses a rung (≈ 9 % apart), the schemes reuse their
cached exponentials, and a 1-ulp difference in ``max |u|`` between two code
paths cannot change ``dt``.

Reproducibility. Given the same parameters, random generator state and
sequence of ``dt``, two ``Flow`` objects — in one process or in two — evolve
bitwise identically (FFT plans come from a shared wisdom file, see
:mod:`.fft`; no threads outside FFTW; the forcing draws the same number of
normals every step). The explicit terms at the start of each step are always
computed from the sampling fields' buffers, whether or not they were asked
for, so sampling never changes the flow.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from .diagnostics import RunningAverage, energy, flow_statistics, spectrum
from .fft import spectral_zeros
from .grid import BOX_LENGTH, SpectralGrid
from .params import Parameter, ParameterError, resolve
from .time_stepping import SCHEMES, Equation
from .flow2d import Vorticity2D
from .flow3d import Velocity3D

__all__ = ["Flow", "EQUATIONS", "SHARED_PARAMETERS"]

_LADDER = 8  # rungs per factor 2 in the CFL time-step ladder

#: The equation of each dimension; each declares its own parameters (its forcing).
EQUATIONS: dict[int, type[Equation]] = {2: Vorticity2D, 3: Velocity3D}

#: Keys every flow has, with the 2D defaults (an equation's ``DEFAULTS`` replace some, e.g. 3D's).
SHARED_PARAMETERS: tuple[Parameter, ...] = (
    Parameter("dimension", 2, "space dimension: 2 (vorticity form, eq. 1) or 3 (Navier–Stokes, eq. 2)",
              kind="int", low=2, high=3),
    Parameter("n", 256, "collocation points per side of the 2π-periodic box (paper: 256 in 2D, 128 in 3D)",
              kind="int", low=8, high=2048, even=True),
    Parameter("nu", 0.002, "kinematic viscosity ν (paper: 0.002 in 2D and 3D)",
              unit="length²/time", low=0.0, low_open=True),
    Parameter("alpha", 0.05, "linear friction α (paper: 0.05 in 2D, 0 in 3D)",
              unit="1/time", low=0.0),
    Parameter("cfl", 0.5, "Courant number: dt <= cfl·Δx / max|u|",
              low=0.0, high=2.0, low_open=True),
    Parameter("dt_max", 0.01, "upper bound of the time step", unit="time", low=0.0, low_open=True),
    Parameter("scheme", "auto", "time scheme: auto (rk3 in 2D, etd_ab2 in 3D, as in the paper), "
              "rk3 (integrating-factor SSP-RK3) or etd_ab2 (exponential Adams–Bashforth 2)",
              kind="str", choices=("auto", "rk3", "etd_ab2")),
    Parameter("threads", 1, "FFTW threads (results are reproducible for a given value)",
              kind="int", low=1, high=64),
    Parameter("initial_condition", "noise", "noise (random solenoidal field peaked at "
              "initial_peak_wavenumber), taylor_green, or abc (3D Arnold–Beltrami–Childress)",
              kind="str", choices=("noise", "taylor_green", "abc")),
    Parameter("initial_energy", 0.5, "kinetic energy ½⟨|u|²⟩ of the initial condition (> 0: the "
              "reference statistics u_rms, ω_rms of an unspun flow scale V_s, B and ω₀)",
              unit="length²/time²", low=0.0, low_open=True),
    Parameter("initial_peak_wavenumber", 4.0, "peak of the initial 'noise' spectrum "
              "E(k) ∝ k⁴ exp(−2 k²/k_p²)", unit="2π/L", low=1.0),
    Parameter("seed", 0, "seed of the forcing generator when none is passed in", kind="int", low=0),
)

RK3_STIFFNESS_LIMIT = 40.0
"""Largest ``(ν k²_max + α)·dt_max`` accepted with the integrating-factor RK3 scheme.

Its stages multiply by ``exp(+(ν k² + α) dt/2)`` and divide again, so rounding
errors grow like ``exp(x/2)·ε``. Measured on 32² (tests/test_faults.py, docs/protocol.md):
the flow blows up from ``x ≈ 295`` (ν alone, k²_max the largest |k|² of the grid)
and ``x ≈ 50`` (α alone, every mode amplified); 40 stays below both. The
exponential AB2 scheme is stable for any ν, α (measured up to 10⁸)."""

_GRID_KEYS = ("dimension", "n")
_INITIAL_KEYS = ("initial_condition", "initial_energy", "initial_peak_wavenumber")


def _dimension(given: Mapping[str, Any]) -> int:
    """The validated ``dimension`` of a flow section (2 when absent)."""
    return resolve(SHARED_PARAMETERS[:1], {k: v for k, v in given.items() if k == "dimension"}).dimension


def _check_stability(values: Mapping[str, Any]) -> None:
    """Refuse ν, α, dt_max that make the integrating-factor RK3 scheme blow up (:data:`RK3_STIFFNESS_LIMIT`).

    The CFL number needs no bound beyond its range (cfl <= 2): measured on 32²
    with RK3 and initial energies up to 10³, no run blew up at cfl = 2.
    """
    dim = values["dimension"]
    scheme = values["scheme"] if values["scheme"] != "auto" else EQUATIONS[dim].DEFAULT_SCHEME
    if scheme != "rk3":
        return
    nu, alpha, dt_max, n = values["nu"], values["alpha"], values["dt_max"], values["n"]
    k2_max = dim * (n / 2) ** 2
    stiffness = (nu * k2_max + alpha) * dt_max
    if stiffness <= RK3_STIFFNESS_LIMIT:
        return
    limit = RK3_STIFFNESS_LIMIT
    name, value, allowed = (("alpha", alpha, f"alpha <= {limit / dt_max - nu * k2_max:.4g}")
                            if alpha * dt_max > limit / 2 else
                            ("nu", nu, f"nu <= {(limit / dt_max - alpha) / k2_max:.4g}"))
    raise ParameterError(
        f"parameter '{name}' = {value!r} is invalid: the flow would blow up, (nu·k²_max + alpha)·dt_max = "
        f"{stiffness:.4g} with k²_max = {k2_max:g} (n = {n}), dt_max = {dt_max:g}; rk3 is stable for at "
        f"most {limit:g}: allowed {allowed}, or dt_max <= {limit / (nu * k2_max + alpha):.4g}, or "
        "scheme etd_ab2")


class Flow:
    """Pseudospectral DNS of eq. (1) (2D) or eq. (2) (3D) of the paper on the 2π-periodic box."""

    # ----------------------------------------------------------------- set-up
    @staticmethod
    def parameters(dim: int) -> tuple[Parameter, ...]:
        """The declarations of a ``dim``-dimensional flow: the shared keys, with that equation's
        defaults and initial conditions, then the equation's own keys (its forcing)."""
        if dim not in EQUATIONS:
            raise ParameterError(f"parameter 'dimension' = {dim!r} is invalid: allowed one of "
                                 f"{', '.join(map(str, EQUATIONS))}")
        equation = EQUATIONS[dim]
        shared = []
        for p in SHARED_PARAMETERS:
            if p.name == "dimension":
                p = dataclasses.replace(p, default=dim)
            elif p.name == "initial_condition":
                p = dataclasses.replace(p, choices=("noise",) + equation.ANALYTIC_FLOWS)
            elif p.name in equation.DEFAULTS:
                p = dataclasses.replace(p, default=equation.DEFAULTS[p.name])
            shared.append(p)
        return tuple(shared) + equation.PARAMETERS

    @classmethod
    def resolve_parameters(cls, params: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """Validate a flow section and fill in the defaults of its dimension.

        Refused with a :class:`ParameterError` naming the key: ``length`` (the
        box side is fixed at 2π), a key of the other dimension's equation, an
        unknown key (the message lists the allowed ones), a value out of range.
        """
        given = dict(params or {})
        dim = _dimension(given)
        if "length" in given:
            raise ParameterError(f"parameter 'length' = {given['length']!r} is invalid: the box side "
                                 f"is fixed at L = 2π ({BOX_LENGTH!r}); remove the key")
        own = [p.name for p in EQUATIONS[dim].PARAMETERS]
        for other, equation in EQUATIONS.items():
            for p in equation.PARAMETERS:
                if other != dim and p.name in given:
                    raise ParameterError(f"parameter '{p.name}' is invalid: it belongs to the {other}D "
                                         f"equation; this flow has dimension {dim} ({dim}D keys: "
                                         f"{', '.join(own)})")
        values = resolve(cls.parameters(dim), given, section="flow").as_dict()
        EQUATIONS[dim].check_parameters(values)
        _check_stability(values)
        return values

    def __init__(self, params: Mapping[str, Any] | None = None,
                 rng: np.random.Generator | None = None) -> None:
        values = self.resolve_parameters(params)
        self._build(values)
        self.rng = rng if rng is not None else np.random.default_rng(values["seed"])
        self.state_hat[...] = self._initial_state()
        self.forcing_start()

    def _build(self, values: dict[str, Any]) -> None:
        self.params = dict(values)
        self.dim, self.n = values["dimension"], values["n"]
        self.grid = SpectralGrid(self.n, self.dim)
        self.length = self.grid.length
        self.equation: Equation = EQUATIONS[self.dim].from_parameters(self.grid, values)
        self.forcing = self.equation.forcing
        name = values["scheme"] if values["scheme"] != "auto" else self.equation.DEFAULT_SCHEME
        self.scheme_name = name
        self.scheme = SCHEMES[name](self.equation)
        self.state_hat = spectral_zeros(self.equation.state_shape, self.dim)
        self.time = 0.0
        self.step_index = 0
        self.last_dt = 0.0
        self._fields: np.ndarray | None = None
        self._gradient: np.ndarray | None = None
        self._gradient_fft: Any = None
        self._tendency0: np.ndarray | None = None
        self._reference: dict[str, float] | None = None

    def forcing_start(self) -> None:
        """(Re)draw the forcing from its stationary distribution with :attr:`rng`."""
        if self.forcing is not None:
            self.forcing.start(self.rng)
            self._fields = None  # the start-of-step explicit terms hold the forcing

    def _initial_state(self) -> np.ndarray:
        g, p, equation = self.grid, self.params, self.equation
        ic = p["initial_condition"]
        axes = tuple(range(1, self.dim + 1))
        if ic == "noise":
            noise = self.rng.standard_normal((self.dim,) + g.physical_shape)
            u_hat = np.fft.rfftn(noise, axes=axes)
            k = np.sqrt(g.k2)
            kp = p["initial_peak_wavenumber"]
            # per-mode amplitude for E(k) ∝ k⁴ exp(−2k²/kp²): modes per shell ∝ k^{d−1}
            amplitude = k ** ((4.0 - (self.dim - 1)) / 2.0) * np.exp(-(k / kp) ** 2)
            u_hat = u_hat * amplitude
        else:
            u_hat = np.fft.rfftn(equation.analytic_velocity(ic), axes=axes)
        state = equation.state_from_velocity_hat(u_hat)
        e = energy(g, equation.velocity_hat(state))
        target = p["initial_energy"]
        return state * (math.sqrt(target / e) if e > 0 else 0.0)

    # --------------------------------------------------------------- stepping
    def sampling_fields(self) -> np.ndarray:
        """Physical ``[u_x, u_y(, u_z), ω (2D) or ω_x, ω_y, ω_z]`` at :attr:`time`.

        Shape ``(dim + n_omega, n, …, n)``, float64, C-contiguous, read-only.
        Computed once per step, together with the explicit terms the next
        :meth:`step` starts from (:meth:`.Equation.explicit_terms_and_fields`),
        and cached; the array is a view of a solver buffer, valid until the
        next :meth:`step` (copy it to keep it).
        """
        if self._fields is None:
            self._tendency0 = self.scheme.first_tendency
            fields = self.equation.explicit_terms_and_fields(self.state_hat, self._tendency0).view()
            fields.flags.writeable = False
            self._fields = fields
        return self._fields

    def sample(self, positions: np.ndarray) -> np.ndarray:
        """Velocity and vorticity at ``positions`` ``(count, dim)``: ``(count, dim + n_omega)``.

        Bilinear (2D) / trilinear (3D) periodic interpolation of
        :meth:`sampling_fields` (:func:`.sampling.interpolate`).
        """
        from .sampling import interpolate

        return interpolate(self.sampling_fields(), positions, self.length)

    def velocity_gradient_fields(self) -> np.ndarray:
        """Physical ``∂u_i/∂x_j`` at :attr:`time`, shape ``(dim·dim, n, …, n)``, row ``i·dim + j``.

        Spectral derivatives of the (dealiased) velocity, ``i k_j û_i``;
        computed only when asked, once per step, and cached like
        :meth:`sampling_fields` (read-only, valid until the next :meth:`step`).
        For controllers that need the local flow's gradient (e.g. surfing,
        ô ∝ exp(τ∇u)ᵀT̂). An equation that knows a cheaper way gives it
        (2D: two transforms, ``Vorticity2D.velocity_gradient``); else dim².
        """
        if self._gradient is None:
            from .fft import RealFFT

            d, g = self.dim, self.grid
            if hasattr(self.equation, "velocity_gradient"):
                gradient = self.equation.velocity_gradient(
                    self.state_hat, self.equation.vorticity_from_fields(self.sampling_fields()))
            else:
                if self._gradient_fft is None:
                    self._gradient_fft = RealFFT(self.n, d, batch=d * d, truncated=True)
                fft, u_hat = self._gradient_fft, self.velocity_hat()
                for i in range(d):
                    for j in range(d):
                        np.multiply(u_hat[i], 1j * g.k[j] / g.normalisation, out=fft.spectral[i * d + j])
                gradient = fft.backward().view()
            gradient.flags.writeable = False
            self._gradient = gradient
        return self._gradient

    def sample_velocity_gradient(self, positions: np.ndarray) -> np.ndarray:
        """``∂u_i/∂x_j`` at ``positions`` ``(count, dim)``: ``(count, dim, dim)``, interpolated like u."""
        from .sampling import interpolate

        count = np.shape(positions)[0]
        return interpolate(self.velocity_gradient_fields(), positions, self.length).reshape(
            count, self.dim, self.dim)

    def max_speed(self) -> float:
        """``max_x |u|`` over the collocation points at :attr:`time`."""
        u = self.sampling_fields()[: self.dim]
        return math.sqrt(float(np.max(np.einsum("i...,i...->...", u, u))))

    def cfl_dt(self) -> float:
        """The CFL time step: ``min(cfl·Δx/max|u|, dt_max)`` rounded down to the ladder ``dt_max·2^{-j/8}``."""
        dt_max, speed = self.params["dt_max"], self.max_speed()
        limit = self.params["cfl"] * self.grid.dx / speed if speed > 0 else math.inf
        if limit >= dt_max:
            return dt_max
        j = max(0, math.ceil(_LADDER * math.log2(dt_max / limit)))
        dt = dt_max * 2.0 ** (-j / _LADDER)
        while dt > limit:
            j += 1
            dt = dt_max * 2.0 ** (-j / _LADDER)
        return dt

    def step(self, dt: float | None = None) -> float:
        """Advance one time step (``cfl_dt()`` if ``dt`` is None); return the ``dt`` used."""
        if dt is None:
            dt = self.cfl_dt()
        dt = float(dt)
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ValueError(f"time step must be positive and finite, got {dt}")
        self.sampling_fields()  # the start-of-step fields and explicit terms, whether sampled or not
        self.scheme.step(self.state_hat, self.time, dt, tendency0=self._tendency0)
        if self.forcing is not None:
            self.forcing.advance(dt, self.rng)
        self.time += dt
        self.step_index += 1
        self.last_dt = dt
        self._fields = self._gradient = None
        return dt

    def run(self, duration: float, callback: Callable[["Flow"], None] | None = None) -> int:
        """Step with :meth:`cfl_dt` until ``time`` has advanced by ``duration``; return the steps made."""
        end, steps = self.time + duration, 0
        while self.time < end - 1e-12:
            self.step()
            steps += 1
            if callback is not None:
                callback(self)
        return steps

    # ------------------------------------------------------------ diagnostics
    def velocity(self) -> np.ndarray:
        """Physical velocity ``(dim, n, …, n)`` at :attr:`time` (a copy)."""
        return self.sampling_fields()[: self.dim].copy()

    def vorticity(self) -> np.ndarray:
        """Physical vorticity: ``(n, n)`` in 2D, ``(3, n, n, n)`` in 3D (a copy)."""
        return self.equation.vorticity_from_fields(self.sampling_fields()).copy()

    def velocity_hat(self) -> np.ndarray:
        """Spectral velocity ``(dim, *spectral_shape)``."""
        return self.equation.velocity_hat(self.state_hat)

    def vorticity_hat(self) -> np.ndarray:
        """Spectral vorticity ``(n_omega, *spectral_shape)``."""
        return self.equation.vorticity_hat(self.state_hat)

    def injection_rate(self) -> float:
        """Energy injection rate ``⟨u·f⟩`` of the forcing at :attr:`time`."""
        return self.equation.injection_rate(self.state_hat)

    def diagnostics(self) -> dict[str, float]:
        """Energy, enstrophy, u_rms, ω_rms, τ_Ω, λ, R_λ, k_max η, injection and dissipation rates, time, dt."""
        p = self.params
        out = flow_statistics(self.grid, self.velocity_hat(), self.vorticity_hat(), p["nu"], p["alpha"])
        out["injection_rate"] = self.injection_rate()
        out["time"] = self.time
        out["dt"] = self.last_dt
        out["step"] = float(self.step_index)
        return out

    def spectrum(self) -> tuple[np.ndarray, np.ndarray]:
        """Shell-summed energy spectrum ``(k, E(k))``, ``Σ E(k) = energy``."""
        return spectrum(self.grid, self.velocity_hat())

    # ------------------------------------------------------ reference statistics
    @property
    def reference_statistics(self) -> dict[str, float]:
        """Time averages over the spin-up's averaging window (u_rms, omega_rms, tau_omega, R_λ, …).

        If none were measured (:meth:`measure_reference_statistics`), the
        instantaneous values, with ``averaging_time = 0``.
        """
        if self._reference is not None:
            return dict(self._reference)
        d = self.diagnostics()
        out = {key: d[key] for key in ("u_rms", "omega_rms", "tau_omega", "reynolds_lambda",
                                       "taylor_microscale", "energy", "enstrophy", "injection_rate",
                                       "dissipation_viscous", "dissipation_friction", "kmax_eta", "dt")}
        out.update(averaging_time=0.0, samples=1.0)
        return out

    def measure_reference_statistics(self, duration: float, every: int = 10,
                                     callback: Callable[["Flow"], None] | None = None) -> dict[str, float]:
        """Run for ``duration`` and store time averages of the diagnostics (sampled every ``every`` steps)."""
        average = RunningAverage()
        since = 0.0

        def sample(flow: "Flow") -> None:
            nonlocal since
            since += flow.last_dt
            if flow.step_index % every == 0:
                average.add(flow.diagnostics(), since)
                since = 0.0
            if callback is not None:
                callback(flow)

        self.run(duration, sample)
        if average.samples == 0:
            average.add(self.diagnostics(), since)
        self._reference = average.result()
        return dict(self._reference)

    # --------------------------------------------------------------- save/load
    def save(self, path: str | Path) -> None:
        """Write the restartable state to ``path`` (``.npz``): state, time, step, RNG, parameters, statistics."""
        extra = {}
        if self.forcing is not None:
            extra.update({"forcing_" + k: v for k, v in self.forcing.get_state().items()})
        extra.update({"scheme_" + k: np.asarray(v) for k, v in self.scheme.history().items()})
        bit = self.rng.bit_generator
        np.savez(path, state_hat=self.state_hat, time=self.time, step_index=self.step_index,
                 last_dt=self.last_dt,
                 rng_state=json.dumps({"name": type(bit).__name__, "state": bit.state}),
                 params=json.dumps(self.params),
                 reference_statistics=json.dumps(self._reference), **extra)

    @classmethod
    def load(cls, path: str | Path, overrides: Mapping[str, Any] | None = None) -> "Flow":
        """Restore a :meth:`save` d flow; ``overrides`` may change everything but the grid.

        Keys equal to the saved values are accepted (a run file's whole
        ``flow`` section may be passed); ``dimension``/``n`` must match;
        initial-condition keys are ignored (the state comes from the file); a
        different ``seed`` reseeds the forcing generator; changed forcing
        parameters restart the forcing from the generator. The overrides are
        checked like any flow section (no ``length``, no key of the other
        dimension); the saved parameters of older files may hold such keys
        (``length``, the other equation's defaults), which are dropped.
        """
        with np.load(path, allow_pickle=False) as data:
            saved = json.loads(str(data["params"]))
            accepted = {p.name for p in cls.parameters(_dimension(saved))}
            saved = {k: v for k, v in saved.items() if k in accepted}
            overrides = dict(overrides or {})
            for key in _GRID_KEYS:
                if key in overrides and key in saved:
                    value = resolve([p for p in SHARED_PARAMETERS if p.name == key], {key: overrides[key]}
                                    ).as_dict()[key]
                    if value != saved[key]:
                        raise ParameterError(f"parameter '{key}' = {overrides[key]!r} is invalid: the "
                                             f"saved flow {path} has {key} = {saved[key]!r}")
            merged = {**saved, **{k: v for k, v in overrides.items() if k not in _INITIAL_KEYS}}
            values = cls.resolve_parameters(merged)
            for key in _INITIAL_KEYS:
                values[key] = saved.get(key, values[key])
            flow = cls.__new__(cls)
            flow._build(values)
            flow.state_hat[...] = data["state_hat"] * flow.grid.dealias   # the schemes keep it dealiased
            flow.time = float(data["time"])
            flow.step_index = int(data["step_index"])
            flow.last_dt = float(data["last_dt"])
            rng_info = json.loads(str(data["rng_state"]))
            if values["seed"] != saved.get("seed"):
                flow.rng = np.random.default_rng(values["seed"])
            else:
                bit = getattr(np.random, rng_info["name"])()
                bit.state = rng_info["state"]
                flow.rng = np.random.Generator(bit)
            forcing_changed = any(values[p.name] != saved.get(p.name) for p in flow.equation.PARAMETERS)
            if flow.forcing is not None:
                keys = [k for k in data.files if k.startswith("forcing_")]
                if keys and not forcing_changed:
                    flow.forcing.set_state({k[len("forcing_"):]: data[k] for k in keys})
                else:
                    flow.forcing_start()
            if values["scheme"] == saved.get("scheme"):
                flow.scheme.set_history({k[len("scheme_"):]: data[k] for k in data.files
                                         if k.startswith("scheme_")})
            reference = json.loads(str(data["reference_statistics"]))
            flow._reference = reference
        return flow
