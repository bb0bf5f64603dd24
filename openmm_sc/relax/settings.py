"""How a relaxation runs: one settings object for every minimisation of a packing, protocol or sweep task.

:class:`RelaxSettings` holds what every function that relaxes rods used to
take one keyword at a time: the minimiser, the convergence criteria, the
OpenMM platform and precision of the Context it builds, the step and
wall-time limits of each minimisation, the double-precision polish, the FIRE
parameters, the progress bar, the FIRE and L-BFGS check interval and the
stall limit. :func:`openmm_sc.relax.minimize.minimize`,
:func:`openmm_sc.protocols.compression.random_packing`,
:func:`openmm_sc.protocols.moduli.bulk_modulus`,
:func:`~openmm_sc.protocols.moduli.shear_modulus` and the sweep's
:class:`~openmm_sc.ensembles.TaskSettings` take it whole; a variant is
``settings.replace(max_steps=10)``.
"""

from dataclasses import dataclass, field, replace

import numpy as np

from openmm_sc.relax.criteria import ConvergenceCriteria

METHODS = ("fire", "lbfgs", "rigid-lbfgs")
PRECISIONS = (None, "single", "mixed", "double")
PRECONDITIONERS = ("none", "rod-blocks")
"""The rigid-body quasi-Newton method's preconditioners: the scalar ``s.y / y.y`` alone, or the per-rod
contact-stiffness blocks (:mod:`openmm_sc.relax.rod_preconditioner`)."""
RIGID_LBFGS_PRECONDITIONER = "rod-blocks"
"""The rigid-body quasi-Newton method's default preconditioner: the per-rod blocks. From the same random starts, in one
run of the same code, they took fewer evaluations in every case measured
(``benchmarks/results/rod_preconditioner_alpha*.json``): at alpha = 40, N = 2944, p = 1e-4, 15,678 to 16,835 where
the scalar scaling took 23,909 to 89,994 (seeds 3 to 5); at p = 1e-5, 98,679 against 352,247 (seed 3); at
alpha = 10, N = 1000, p = 1e-3, 6 to 39 % fewer (seeds 1 to 3)."""


@dataclass(frozen=True)
class RelaxSettings:
    """The settings of every minimisation of one relaxation (a packing, a strain protocol, a sweep task).

    Attributes
    ----------
    method : {"rigid-lbfgs", "fire", "lbfgs"}
        The minimiser: quasi-Newton in the rods' rigid-body coordinates
        (:mod:`openmm_sc.relax.rigid_lbfgs`), FIRE on the Context's FIRE
        integrator, or OpenMM's LocalEnergyMinimizer.
    criteria : ConvergenceCriteria
        The convergence criterion and its tolerances (the strict residual
        criterion, ``max |F_i| < 1e-9 k_n d`` and ``max |tau_i| < 1e-9 k_n d^2``,
        by default).
    platform : str
        OpenMM platform of the Contexts that packings and protocols build
        (:func:`~openmm_sc.relax.minimize.minimize` runs on the Context it is given).
    precision : {None, "single", "mixed", "double"}
        GPU precision of those Contexts (None: the platform's default).
    max_steps : int
        Step limit of each minimisation (FIRE steps; L-BFGS or quasi-Newton iterations).
    max_time : float or None
        Wall-time limit of each minimisation (s); None: none.
    polish : bool
        Finish a minimisation that stops at a GPU platform's numerical floor
        in double precision on the CPU (OpenCL, CUDA and HIP only), see
        :mod:`openmm_sc.relax.minimize`.
    fire_parameters : dict or None
        Keyword arguments of :class:`openmm_sc.integrators.fire.FIREIntegrator`
        for the Contexts that packings and protocols build.
    progress : bool
        Show a tqdm progress bar of each minimisation's residual.
    check_interval : int
        Steps between convergence checks of FIRE and L-BFGS (the quasi-Newton
        method checks every iteration).
    stall_steps : int or None
        Steps (iterations) without progress after which a minimisation that
        may be polished stops as ``"stalled"`` (None: the method's
        :data:`~openmm_sc.relax.minimize.STALL_STEPS`).
    preconditioner : {None, "none", "rod-blocks"}
        The rigid-body quasi-Newton method's preconditioner (:data:`PRECONDITIONERS`;
        ``"rod-blocks"`` with :class:`~openmm_sc.relax.rod_preconditioner.RodPreconditioning`'s
        defaults). None: the method's own, :data:`RIGID_LBFGS_PRECONDITIONER` for ``"rigid-lbfgs"``
        and ``"none"`` for the others, which take no other (:attr:`effective_preconditioner`).
    """

    method: str = "rigid-lbfgs"
    criteria: ConvergenceCriteria = field(default_factory=ConvergenceCriteria)
    platform: str = "Reference"
    precision: str | None = None
    max_steps: int = 2_000_000
    max_time: float | None = None
    polish: bool = True
    fire_parameters: dict | None = field(default=None, hash=False)
    progress: bool = False
    check_interval: int = 200
    stall_steps: int | None = None
    preconditioner: str | None = None

    def __post_init__(self):
        if self.method not in METHODS:
            raise ValueError(f"RelaxSettings: method = {self.method!r}; use one of {METHODS}")
        if not isinstance(self.criteria, ConvergenceCriteria):
            raise ValueError(f"RelaxSettings: criteria = {self.criteria!r} must be a ConvergenceCriteria")
        if self.precision not in PRECISIONS:
            raise ValueError(f"RelaxSettings: precision = {self.precision!r}; use one of {PRECISIONS}")
        for name in ("max_steps", "check_interval"):
            _check_positive_integer(name, getattr(self, name))
        if self.stall_steps is not None:
            _check_positive_integer("stall_steps", self.stall_steps)
        if self.max_time is not None and not self.max_time >= 0:
            raise ValueError(f"RelaxSettings: max_time = {self.max_time!r} must be at least 0 s")
        if self.preconditioner is not None and self.preconditioner not in PRECONDITIONERS:
            raise ValueError(f"RelaxSettings: preconditioner = {self.preconditioner!r}; use one of {PRECONDITIONERS}")
        if self.preconditioner not in (None, "none") and self.method != "rigid-lbfgs":
            raise ValueError(f"RelaxSettings: preconditioner = {self.preconditioner!r} is for method = "
                             f"'rigid-lbfgs', not {self.method!r}")
        if not isinstance(self.polish, bool | np.bool_):
            raise ValueError(f"RelaxSettings: polish = {self.polish!r}; use True or False")

    @property
    def effective_preconditioner(self):
        """The preconditioner that runs: :attr:`preconditioner`, or where it is None the method's own."""
        if self.preconditioner is not None:
            return self.preconditioner
        return RIGID_LBFGS_PRECONDITIONER if self.method == "rigid-lbfgs" else "none"

    def replace(self, **changes):
        """These settings with ``changes`` (field names and values), checked again."""
        return replace(self, **changes)


def _check_positive_integer(name, value):
    if not (isinstance(value, int | np.integer) and not isinstance(value, bool) and value > 0):
        raise ValueError(f"RelaxSettings: {name} = {value!r} must be a positive integer")
