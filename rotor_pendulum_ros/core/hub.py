"""Hub loads of N_b identical, equally spaced blades from one blade's root loads.

Frames (Johnson, Rotorcraft Aeromechanics, 2013, ch. 16): the hub frame has x aft, y
starboard, z up; blade m sits at azimuth psi_m = psi + 2 pi m / N_b, psi = Omega t
measured from aft, the rotor turning counter-clockwise seen from above.  The blade frame
has x radial (e_r = (cos psi_m, sin psi_m, 0)), y in the direction of rotation (e_t =
(-sin psi_m, cos psi_m, 0)) and z up, as the model's rotating frame.

What a blade applies to the hub, from the root loads in the paper's sign convention
(checked on statics: a tip force up gives v_z = +F and m_y = +R F, and the hub receives
+F up and R F about -y): force (0, v_y, v_z), moment (m_x, -m_y, m_z) about the root,
plus the hub offset e: moment (m_x, -m_y - e v_z, m_z + e v_y) about the hub centre.  The
harmonic (radial) centrifugal force is not part of the linear model.

A rotating-frame load of order k, Re(A e^{i k psi_m}) on every blade, summed over the
blades keeps sum_m e^{i n psi_m} = N_b e^{i n psi} for n = 0 mod N_b, else 0
(docs/notes/damping-hub-estimation.md):
the vertical force and the shaft torque (z) of order k pass to the fixed order n = k when
N_b divides k; the in-plane components, X + i Y = sum_m (A_r + i A_t)^(m) e^{i psi_m},
pass k = n - 1 and k = n + 1 to the fixed order n = p N_b.  A fixed-frame component is
given as the complex C of Re(C e^{i n psi}).  Order n = 0 is the steady hub load that the
in-plane components of the 1/rev blade loads give (k = n + 1 = 1; the vertical force and
the torque would need a steady blade load): its C is real, the load itself.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import ConfigError


def blade_loads_on_hub(root, hub_offset):
    """(force, moment) in the blade frame, each (3,) complex (or (3, n) for root loads given
    as arrays of n), that a blade with root loads ``root`` {m_x, m_z, m_y, v_y, v_z}
    applies to the hub, the moment about the hub centre (``hub_offset`` e [m] from the axis
    to the root)."""
    e = float(hub_offset)
    r = {k: np.asarray(root[k], dtype=complex) for k in ("m_x", "m_z", "m_y", "v_y", "v_z")}
    f = np.stack([np.zeros_like(r["v_y"]), r["v_y"], r["v_z"]])
    m = np.stack([r["m_x"], -r["m_y"] - e * r["v_z"], r["m_z"] + e * r["v_y"]])
    return f, m


def reached_orders(blade_orders, blades):
    """The fixed-frame orders n = p N_b >= 0 that rotating-frame loads of the orders
    ``blade_orders`` reach (k - 1, k or k + 1 a multiple of N_b), sorted; 0 (steady) from
    k = 1 whatever N_b."""
    if isinstance(blades, bool) or not isinstance(blades, (int, np.integer)) or blades < 1:
        raise ConfigError("rotor.blades", blades, "must be an integer >= 1")
    N = int(blades)
    return sorted(
        {
            n
            for k in blade_orders
            for n in (int(k) - 1, int(k), int(k) + 1)
            if n >= 0 and n % N == 0
        }
    )


@dataclass
class HubHarmonic:
    """
    One fixed-frame order n = p N_b.

    Force and moment (hub frame, x aft, y starboard, z up; N and N m), each the complex C of Re(C
    e^{i n psi}); (3,) arrays, or (3, n) for n rotor speeds at once (:func:`hub_harmonics` of array
    root loads).
    """

    order: int
    frequency: float
    force: np.ndarray
    moment: np.ndarray

    def as_dict(self) -> dict:
        def pair(v):
            return [float(v.real), float(v.imag)]

        return {
            "order": self.order,
            "frequency_rad_s": float(self.frequency),
            "force": dict(zip("xyz", (pair(v) for v in self.force))),
            "moment": dict(zip("xyz", (pair(v) for v in self.moment))),
        }


def hub_harmonics(
    root_by_order: dict,
    blades: int,
    hub_offset: float,
    rotor_speed: float | np.ndarray,
) -> list:
    """
    Return the fixed-frame harmonics the rotating orders reach.

    ``root_by_order`` {k: root loads of order k} (complex scalars, or arrays over n rotor speeds
    ``rotor_speed``); returns [HubHarmonic] sorted by order (only orders p N_b >= 0 that some k
    reaches; the steady order 0 with real C).
    """
    N = int(blades)
    reached = reached_orders(root_by_order, blades)
    vec = {int(k): blade_loads_on_hub(r, hub_offset) for k, r in root_by_order.items()}
    out = []
    for n in reached:
        parts = []
        for j in (0, 1):  # force, moment
            shape = next(iter(vec.values()))[j].shape
            C = np.zeros(shape, dtype=complex)
            if n in vec:  # z: the same order on every blade
                C[2] = N * vec[n][j][2]
            P = 0.5 * N * (vec[n - 1][j][0] + 1j * vec[n - 1][j][1]) if n - 1 in vec else 0.0
            Qc = 0.5 * N * (vec[n + 1][j][0] - 1j * vec[n + 1][j][1]) if n + 1 in vec else 0.0
            C[0] = P + Qc  # X = Re(P e^{in psi} + Q e^{-in psi}), Qc = conj(Q)
            C[1] = -1j * (P - Qc)
            if n == 0:  # Re(C e^{i 0}) = Re(C): the steady load; its imaginary part is none
                C = C.real.astype(complex)
            parts.append(C)
        w = n * (float(rotor_speed) if np.ndim(rotor_speed) == 0 else np.asarray(rotor_speed))
        out.append(HubHarmonic(n, w, parts[0], parts[1]))
    return out
