"""Position limits as velocity bounds over a command's lifetime, braking-consistent."""

import math

import numpy as np


def safe_speed(room, lifetime: float, max_acceleration):
    """Largest speed v [rad/s] towards a limit ``room`` [rad] away (room >= 0).

    v tau + v^2 / (2 a) <= room, tau the command's lifetime: held for tau and then braked at
    a, the joint stops at the limit.  v tau <= room alone is the plant that drops the command
    at its lifetime (it stops at once); v^2 / (2 a) alone is the braking distance.  Unlike
    min(room / tau, sqrt(2 a room)), following v(room) down to the limit never asks for more
    than a: d(v^2/2)/d(room) = a v / (v + a tau) < a.  Written as
    2 room / (tau + sqrt(tau^2 + 2 room / a)), which is exact for a = inf (room / tau).
    """
    room = np.maximum(room, 0.0)
    with np.errstate(divide='ignore'):
        braking = np.where(np.isfinite(max_acceleration), 2.0 * room / max_acceleration, 0.0)
    return 2.0 * room / (lifetime + np.sqrt(lifetime * lifetime + braking))


class PositionLimit:
    """min_position <= q <= max_position, for joints that have one.

    Args:
        min_position, max_position: the range [rad or m], shape (n,); -inf/inf where none.
        max_acceleration: a [rad/s^2 or m/s^2], shape (n,), inf where none: the joint must
            be able to stop at its limit decelerating at a.
        recover: a joint past a limit is sent back (True), or only kept from going further
            (False: it may hold still; no motion starts that nobody asked for).

    """

    def __init__(self, min_position, max_position, max_acceleration, recover: bool = False):
        self.min_position = np.asarray(min_position, dtype=float)
        self.max_position = np.asarray(max_position, dtype=float)
        self.max_acceleration = np.asarray(max_acceleration, dtype=float)
        self.limited = np.isfinite(self.min_position) & np.isfinite(self.max_position)
        self.recover = recover
        # Constant per arm, built once (bounds runs on every command).
        self._low = np.where(self.limited, self.min_position, 0.0)
        self._high = np.where(self.limited, self.max_position, 0.0)
        self._braking = bool(np.isfinite(self.max_acceleration).any())
        self._all_limited = bool(self.limited.all())

    def bounds(self, q, lifetime: float):
        """Return (lower, upper) [rad/s] for positions ``q`` and a command held ``lifetime`` [s].

        Past max, with ``recover``, the joint returns within one lifetime, unless that is too
        fast to brake before min, then as fast as that braking allows (likewise past min);
        without ``recover`` it may only hold or move back.
        """
        if not (math.isfinite(lifetime) and lifetime > 0.0):
            raise ValueError(f'command lifetime = {lifetime!r} must be finite and > 0 s')
        lim = self.limited
        room_up, room_down = self._high - q, q - self._low
        if self._braking:
            accel = self.max_acceleration
            up, down = safe_speed(room_up, lifetime, accel), safe_speed(room_down, lifetime, accel)
        else:
            # safe_speed without braking, bit for bit: its braking term is 0 for every joint,
            # so the denominator is one number.
            den = lifetime + math.sqrt(lifetime * lifetime + 0.0)
            up = 2.0 * np.maximum(room_up, 0.0) / den
            down = 2.0 * np.maximum(room_down, 0.0) / den
        hi = np.where(room_up >= 0.0, up, room_up / lifetime)
        lo = np.where(room_down >= 0.0, -down, -room_down / lifetime)
        past_max, past_min = room_up < 0.0, room_down < 0.0
        if self.recover:
            clash = lo > hi
            hi = np.where(clash & past_max, lo, hi)
            lo = np.where(clash & past_min, hi, lo)
        else:
            hi = np.where(past_max, 0.0, hi)
            lo = np.where(past_min, 0.0, lo)
            # Past max and too fast to brake before min: 0 is the only safe command left.
            lo = np.minimum(lo, hi)
        if self._all_limited:
            return lo, hi
        return np.where(lim, lo, -math.inf), np.where(lim, hi, math.inf)
