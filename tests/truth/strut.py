"""An analytic hydro-pneumatic strut that is *not* the reference model: the physics of the
independent runs and the exact truth the accuracy tests compare against.

Nothing here comes from ``rigctl.model`` or ``rigctl.rig`` (this module imports nothing of
rigctl); every law is a textbook one, written out with its units:

* **Geometry**: a 36 mm plunger (the thesis prototype has 32 mm), effective area
  ``A = π d² / 4`` = 1.0179e-3 m².
* **Gas spring**: two accumulators of 0.21 l and 0.055 l gas volume at the charge position
  (displacement 0), both at ``p0`` = 6.8 MPa gauge there, with a *polytropic* gas,
  ``p·V^n = const`` with ``n = 1.15`` (between isothermal, 1, and adiabatic, 1.4, for nitrogen;
  e.g. Çengel & Boles, *Thermodynamics*, sec. 4-1). The oil is incompressible and the floating
  pistons massless and frictionless, so the oil side reads the gas pressure and the connected
  gas volumes shrink by ``A·x`` together. Connected accumulators share one pressure; with the
  same ``n`` and the same pressure at a switch, each keeps its share of the volume, so for a
  selection ``S`` switched at ``(x_s, p_s)``::

      p_abs(x) = p_s,abs · (V_S / (V_S - A·(x - x_s)))^n,     V_S = Σ_{i∈S} V_i(x_s)

  and the spring force is ``F_s = A·(p_abs - p_atm)`` (gauge pressure times area).
* **Valve block** (the pressure drop ``Δp = p_strut - p_acc`` times ``A``, signed like the
  velocity): a pilot-operated proportional valve, not an orifice law. Below its knee the bleed
  is laminar plus turbulent, ``F = c1(I)·u + c2(I)·u²`` with ``u = |v|`` (rebound: ``c2 = 0``,
  purely linear); the bleed area grows with the coil current as ``a(I) = 1 + 0.5·I + 1.2·I²``
  (``c1 ∝ 1/a``, ``c2 ∝ 1/a²``); the pilot stage opens the main stage at a current-dependent
  knee force ``F_k(I) = F_k0·(1 - β·I/1.5 A)``. Above the knee the force is *digressive*:
  linear in compression, ``F = F_k + r·s_k·(u - u_k)``, saturating in rebound,
  ``F = F_k + r·s_k·(u - u_k) / (1 + (u - u_k)/u_sat)``, with ``s_k`` the slope just below
  the knee; so the knee ``(u_k, F_k)`` is a sharp change of slope (by ``r`` ≈ 0.2), at a
  velocity solved exactly from the quadratic. 0 A is the hardest setting. Compression is thus
  progressive-then-linear, rebound linear-then-saturating; neither is an orifice law.
  ``ValveBranch.opening_width_rel`` > 0 makes the main stage open *progressively* instead
  (``TruthStrut._progressive``): the slope falls from the bleed's to ``r·s_k`` along a logistic
  in velocity, 5 % to 95 % of the way over ``u_k ∓ 2.94·w`` with ``w = opening_width_rel·u_k``;
  such a curve has no knee and no single blow-off point.
* **Friction**: Coulomb + Stribeck + viscous (Armstrong-Hélouvry, *Control of Machines with
  Friction*, 1991; the exponent-2 Stribeck curve), regularised at zero speed with a tanh::

      F_f(v) = tanh(v/ε) · (F_C + (F_S - F_C)·exp(-(|v|/v_S)²)) + σ·v

  with its own ``F_S``, ``F_C``, ``v_S`` per direction. The static (breakaway) friction is
  the supremum of ``|F_f|`` in that direction (≈ ``F_S``), the dynamic friction the Coulomb
  level ``F_C`` (the plateau at low constant speed, where the Stribeck term has died out;
  the viscous term adds σ·|v|, 8 N at 1 m/s). Optionally (``friction_pressure_N_Pa``) the
  magnitude grows with the strut pressure by ``k·p_strut`` (a lip seal pressed on by the oil,
  ``friction_at``); 0 by default.
* **Load cell**: at the fixed end, so it reads ``F = A·p_strut,gauge + F_f(v)``; no moving
  mass between it and the strut.

Sign convention (rigctl's): displacement, velocity and force positive in compression. A
positive velocity pushes oil from the strut into the accumulators, so ``p_strut > p_acc``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

#: accumulator selections by name, as procedure files and the analysis name them
SELECTIONS: dict[str, tuple[bool, bool]] = {
    "1": (True, False),
    "2": (False, True),
    "both": (True, True),
    "none": (False, False),
}


def selection_name(acc1_open: bool, acc2_open: bool) -> str:
    return {v: k for k, v in SELECTIONS.items()}[(bool(acc1_open), bool(acc2_open))]


@dataclass(frozen=True)
class ValveBranch:
    """One direction of the valve block (see the module docstring)."""

    c1_N_s_m: float  # laminar bleed coefficient at 0 A [N/(m/s)]
    c2_N_s2_m2: float  # turbulent bleed coefficient at 0 A [N/(m/s)²]
    knee_force_0A_N: float  # main-stage opening force at 0 A [N]
    knee_current_drop: float  # β: fraction of F_k0 the full 1.5 A takes off
    slope_ratio: float  # r: slope above / slope below the knee
    saturation_m_s: float  # u_sat [m/s]; inf = linear above the knee
    #: w/u_k of a main stage that opens progressively (module docstring); 0 = the sharp knee
    opening_width_rel: float = 0.0


@dataclass(frozen=True)
class FrictionBranch:
    static_N: float  # F_S
    coulomb_N: float  # F_C
    stribeck_m_s: float  # v_S


@dataclass(frozen=True)
class TruthStrut:
    """The analytic strut. Every number a result depends on is here (SI)."""

    piston_diameter_m: float = 0.036
    acc1_volume_m3: float = 0.21e-3
    acc2_volume_m3: float = 0.055e-3
    charge_pressure_Pa: float = 6.8e6  # gauge, at displacement 0, both accumulators
    polytropic_n: float = 1.15
    atmospheric_Pa: float = 101_325.0
    compression: ValveBranch = ValveBranch(17_000.0, 22_000.0, 2600.0, 0.45, 0.20, math.inf)
    rebound: ValveBranch = ValveBranch(17_000.0, 0.0, 2200.0, 0.40, 0.18, 1.0)
    #: bleed area factor a(I) = 1 + k1·I + k2·I² [I in A]
    bleed_area_coeffs: tuple[float, float] = (0.5, 1.2)
    max_current_A: float = 1.5
    friction_compression: FrictionBranch = FrictionBranch(125.0, 48.0, 0.012)
    friction_rebound: FrictionBranch = FrictionBranch(170.0, 72.0, 0.016)
    viscous_N_s_m: float = 8.0
    friction_regularisation_m_s: float = 1e-4  # ε
    #: (compression, rebound) [N/Pa]: the seal friction's magnitude grows by k·p_strut (gauge),
    #: the strut pressure pressing the lips onto the plunger (``friction_at``); 0: it does not
    friction_pressure_N_Pa: tuple[float, float] = (0.0, 0.0)
    notes: dict[str, str] = field(default_factory=dict, compare=False)

    # --- geometry ---------------------------------------------------------------------------

    @property
    def area_m2(self) -> float:
        return math.pi / 4.0 * self.piston_diameter_m**2

    # --- valve block ------------------------------------------------------------------------

    def _branch(self, direction: str) -> ValveBranch:
        if direction not in ("compression", "rebound"):
            raise ValueError(f"direction must be compression or rebound, not {direction!r}")
        return self.compression if direction == "compression" else self.rebound

    def bleed_area_factor(self, current_A: np.ndarray | float) -> np.ndarray:
        k1, k2 = self.bleed_area_coeffs
        i = np.clip(np.asarray(current_A, dtype=float), 0.0, self.max_current_A)
        return 1.0 + k1 * i + k2 * i * i

    def knee(self, direction: str, current_A: float) -> tuple[float, float]:
        """(force [N], velocity [m/s]) of the blow-off knee, signed (rebound negative)."""
        f, u = self._knee_mag(direction, np.asarray(float(current_A)))
        sign = 1.0 if direction == "compression" else -1.0
        return sign * float(f), sign * float(u)

    def _knee_mag(self, direction: str, current_A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        b = self._branch(direction)
        a = self.bleed_area_factor(current_A)
        c1, c2 = b.c1_N_s_m / a, b.c2_N_s2_m2 / a**2
        i = np.clip(current_A, 0.0, self.max_current_A)
        fk = b.knee_force_0A_N * (1.0 - b.knee_current_drop * i / self.max_current_A)
        # the positive root of c2·u² + c1·u - F_k = 0, in the form that stays exact at c2 = 0
        uk = 2.0 * fk / (c1 + np.sqrt(c1 * c1 + 4.0 * c2 * fk))
        return fk, uk

    def damping_force(self, v: np.ndarray | float, current_A: np.ndarray | float) -> np.ndarray:
        """Δp·A [N] of the valve block at velocity ``v`` [m/s] and coil current [A], signed."""
        v = np.asarray(v, dtype=float)
        cur = np.broadcast_to(np.asarray(current_A, dtype=float), v.shape)
        out = np.zeros(v.shape)
        for direction, mask in (("compression", v > 0), ("rebound", v < 0)):
            if not mask.any():
                continue
            u, i = np.abs(v[mask]), cur[mask]
            b = self._branch(direction)
            a = self.bleed_area_factor(i)
            c1, c2 = b.c1_N_s_m / a, b.c2_N_s2_m2 / a**2
            fk, uk = self._knee_mag(direction, i)
            below = c1 * u + c2 * u * u
            slope = b.slope_ratio * (c1 + 2.0 * c2 * uk)
            if b.opening_width_rel > 0.0:
                f = self._progressive(u, uk, c1, c2, slope, b.opening_width_rel * uk)
            else:
                du = np.maximum(u - uk, 0.0)
                above = fk + slope * du / (1.0 + du / b.saturation_m_s)
                f = np.where(u <= uk, below, above)
            out[mask] = f if direction == "compression" else -f
        return out

    @staticmethod
    def _progressive(
        u: np.ndarray, uk: np.ndarray, c1: np.ndarray, c2: np.ndarray, slope: np.ndarray, w: Any
    ) -> np.ndarray:
        """A main stage that opens progressively: the sharp knee's split of the velocity into
        the bleed's share min(u, u_k) and the open stage's max(u - u_k, 0) with max(x, 0)
        replaced by the softplus w·ln(1 + e^(x/w)) (zero at u = 0), so the slope falls from
        the bleed's to ``slope`` along a logistic in u: 5 % of the way at u_k - 2.94·w, 95 % at
        u_k + 2.94·w (ln 19 = 2.94). Linear above (``saturation_m_s`` is not used)."""

        def softplus(x: np.ndarray) -> np.ndarray:
            return w * np.logaddexp(0.0, x / w)

        opened = softplus(u - uk) - softplus(-uk)
        closed = u - opened
        return np.asarray(c1 * closed + c2 * closed * closed + slope * opened)

    def fv(self, direction: str, current_A: float, v: np.ndarray | float) -> np.ndarray:
        """The F–V truth: damping force [N] at velocity ``v`` (signed; its sign must match
        ``direction``) and a constant current."""
        v = np.asarray(v, dtype=float)
        wrong = v < 0 if direction == "compression" else v > 0
        if np.any(wrong):
            raise ValueError("velocity sign does not match the direction")
        return self.damping_force(v, current_A)

    # --- friction ---------------------------------------------------------------------------

    def friction(self, v: np.ndarray | float) -> np.ndarray:
        """Seal friction [N], signed like ``v`` (module docstring)."""
        v = np.asarray(v, dtype=float)
        out = np.empty(v.shape)
        for fb, mask in ((self.friction_compression, v >= 0), (self.friction_rebound, v < 0)):
            u = np.abs(v[mask])
            level = fb.coulomb_N + (fb.static_N - fb.coulomb_N) * np.exp(
                -((u / fb.stribeck_m_s) ** 2)
            )
            out[mask] = np.tanh(v[mask] / self.friction_regularisation_m_s) * level
        return out + self.viscous_N_s_m * v

    def friction_at(self, v: np.ndarray | float, p_strut_Pa: np.ndarray | float) -> np.ndarray:
        """Seal friction [N] at the strut (gauge) pressure ``p_strut_Pa``: ``friction(v)`` plus
        ``tanh(v/ε)·k·p_strut``, ``k`` of ``friction_pressure_N_Pa`` for the direction of ``v``
        (a lip seal whose contact force grows with the pressure behind it: F = F0 + k·p)."""
        v = np.asarray(v, dtype=float)
        p = np.broadcast_to(np.asarray(p_strut_Pa, dtype=float), v.shape)
        k_c, k_r = self.friction_pressure_N_Pa
        k = np.where(v >= 0, k_c, k_r)
        return self.friction(v) + np.tanh(v / self.friction_regularisation_m_s) * k * p

    def friction_static(self, direction: str) -> float:
        """Breakaway friction [N], signed: the largest |F_f| in that direction."""
        sign = 1.0 if direction == "compression" else -1.0
        u = np.geomspace(1e-6, 1.0, 200_001)
        return sign * float(np.max(np.abs(self.friction(sign * u))))

    def friction_dynamic(self, direction: str) -> float:
        """Dynamic (Coulomb) friction [N], signed."""
        fb = self.friction_compression if direction == "compression" else self.friction_rebound
        return fb.coulomb_N if direction == "compression" else -fb.coulomb_N

    # --- gas spring -------------------------------------------------------------------------

    def volumes(self, selection: str) -> float:
        o1, o2 = SELECTIONS[selection]
        return o1 * self.acc1_volume_m3 + o2 * self.acc2_volume_m3

    def spring_pressure(self, x: np.ndarray | float, selection: str) -> np.ndarray:
        """Gauge gas pressure [Pa] of a selection switched at the charge position (x = 0)."""
        vs = self.volumes(selection)
        if vs <= 0:
            raise ValueError("no accumulator connected: the strut is locked")
        return (
            gas_pressure(
                np.asarray(x, dtype=float),
                0.0,
                self.charge_pressure_Pa + self.atmospheric_Pa,
                vs,
                self.area_m2,
                self.polytropic_n,
            )
            - self.atmospheric_Pa
        )

    def spring_force(self, x: np.ndarray | float, selection: str) -> np.ndarray:
        """Spring force [N] = A·p_gauge for a selection switched at the charge position."""
        return self.area_m2 * self.spring_pressure(x, selection)

    def constants(self) -> dict[str, float]:
        """The rig constants a result depends on (SI)."""
        return {
            "piston_diameter_m": self.piston_diameter_m,
            "piston_area_m2": self.area_m2,
            "acc1_volume_m3": self.acc1_volume_m3,
            "acc2_volume_m3": self.acc2_volume_m3,
            "charge_pressure_Pa": self.charge_pressure_Pa,
            "polytropic_n": self.polytropic_n,
            "atmospheric_Pa": self.atmospheric_Pa,
            "oil_compliance_m3_Pa": 0.0,
        }


def gas_pressure(
    x: np.ndarray, x_s: float, p_s_abs: float, v_s: float, area: float, n: float
) -> np.ndarray:
    """Absolute polytropic pressure [Pa] of gas volume ``v_s`` [m³] at ``p_s_abs`` when the
    strut was at ``x_s`` [m], now at ``x``: ``p_s·(V_s / (V_s - A·(x - x_s)))^n``."""
    v = v_s - area * (x - x_s)
    if np.any(v <= 0):
        raise ValueError("the gas volume would vanish: stroke beyond the accumulator")
    return p_s_abs * (v_s / v) ** n


TRUTH = TruthStrut()
