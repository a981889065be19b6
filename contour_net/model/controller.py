"""Contour-Net: the contact-driven state machine around the Hopf CPG (paper section 2.2).

One :meth:`ContourNetController.step` advances N antennas by one control period. The ROS
node calls it with N = 1; the offline tracers call it with thousands. There is no other
implementation of the model.

Order of one step, for each antenna:

1. A contact *event* is the rising edge of the binary contact signal. Whatever the contact
   lasts, only its first step forwards the phase (the "discrete pulse" block of figure 1).
2. The oscillator derivative (x', y') at the moment the contact arrives is recorded: these
   are the contact features of section 3.
3. Any contact switches to sampling mode at once; T_sampling without contact switches back.
4. On an event the phase is forwarded by 180 degrees (x, y -> -x, -y), or, in the
   surface-normal variant (section 3.2), set so that the commanded velocity points along
   the surface normal, the amplitude kept.
5. The velocity command is (s1 x, s2 y) of the current state; then the oscillator advances
   one Euler step with the parameters of the current mode.

``search_recovery`` (beyond the paper, off by default) keeps hold of the object in two ways.
In step 4, an event that ends a step begun at a contact less than a period ago does not
forward by 180 degrees: the chord of that step (from the last contact to this one) is the
surface's direction, and the probe leaves STRIDE_ANGLE off it, forward and away from the
object, so it walks the surface in short even steps that do not swing round a tip. Between
4 and 5, an antenna that has sampled for a whole sampling period without contact is back where
its last contact was (a sampling circle is closed) and has lost the surface; its phase is
forwarded by RECOVERY_FORWARD there, turning the next circle about that point towards where
the surface went, once a period for RECOVERY_FORWARDS periods (a full turn), before searching.

Velocity is commanded from the state *before* the Euler advance, so the first command
after an event is exactly the reversed (or normal-aligned) direction.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from contour_net.model.hopf import amplitude_and_phase, hopf_derivative, hopf_euler_step, state_from_phase
from contour_net.model.params import ContourNetParams

SEARCHING = 0
SAMPLING = 1

# search_recovery: each period lost, the circle through the last contact turns by 45 degrees in
# the oscillator's own sense (best of 30-90 degrees either way, docs/REPRODUCTION.md), eight
# times: every circle through that point, then the paper's searching mode.
RECOVERY_FORWARD = np.pi / 4
RECOVERY_FORWARDS = 8
# search_recovery's stride: leaving 20 degrees off the surface (a step of 2 R sin 20 = 0.68 R on a
# flat one), the probe reaches into the tips the paper's 180 degree forward swings its circle round:
# the largest of 15-35 degrees with all four 2D shapes covered (bench/stride_angle.py).
STRIDE_ANGLE = np.radians(20.0)
# What a CPG's path before its first contact depends on, besides its initial phase: the searching
# oscillator, the step and the joint scales. A world that places its object on that path
# (sim_bridge.simulated_antenna) is right only for the values it placed for.
FREE_MOTION_PARAMS = ('gamma', 'mu_searching', 'omega_searching', 'dt', 's1', 's2')


@dataclass
class StepOutput:
    """What one controller step produced, per antenna (arrays of length N)."""

    velocity: np.ndarray       # (N, 2) joint velocity commands (s1 x, s2 y)
    event: np.ndarray          # (N,) bool: a contact event (rising edge) this step
    state_derivative: np.ndarray  # (N, 2) oscillator (x', y') when the contact arrived
    sampling: np.ndarray       # (N,) bool: sampling mode after this step's switch


class ContourNetController:
    """N independent Contour-Net controllers advanced together."""

    def __init__(self, params: ContourNetParams, n: int = 1, phase=0.0, amplitude=None):
        if int(n) < 1:
            raise ValueError(f'n must be >= 1, got {n!r}')
        self.params = params
        self.n = int(n)
        amplitude = params.mu_searching if amplitude is None else amplitude
        x, y = state_from_phase(np.broadcast_to(amplitude, (self.n,)), np.broadcast_to(phase, (self.n,)))
        self.x = np.array(x, dtype=float)
        self.y = np.array(y, dtype=float)
        self.sampling = np.zeros(self.n, dtype=bool)
        self.in_contact = np.zeros(self.n, dtype=bool)
        self.time_since_contact = np.full(self.n, np.inf)
        self.phase_forwards = np.zeros(self.n, dtype=np.int64)
        self.recovery_forwards = np.zeros(self.n, dtype=np.int64)
        self.stride_forwards = np.zeros(self.n, dtype=np.int64)
        # search_recovery: command-space heading of the last step taken at a contact (NaN before any)
        self.departure_heading = np.full(self.n, np.nan)
        self.steps = 0
        self._scale = np.array([params.s1, params.s2])

    _STATE = ('x', 'y', 'sampling', 'in_contact', 'time_since_contact', 'phase_forwards',
              'recovery_forwards', 'stride_forwards', 'departure_heading')

    def take(self, rows) -> 'ContourNetController':
        """A controller of antennas ``rows`` only, in their current state: a batch drops the
        antennas that are done, so later steps cost only the live ones."""
        rows = np.asarray(rows, dtype=np.int64)
        other = ContourNetController.__new__(ContourNetController)
        other.params, other.n, other.steps, other._scale = self.params, len(rows), self.steps, self._scale
        for name in self._STATE:
            setattr(other, name, getattr(self, name)[rows].copy())
        return other

    def put(self, rows, other: 'ContourNetController') -> None:
        """Write ``other``'s antennas (a ``take`` of this one, advanced since) back as ``rows``."""
        rows = np.asarray(rows, dtype=np.int64)
        if other.n != len(rows):
            raise ValueError(f'{other.n} antennas do not fit {len(rows)} rows')
        for name in self._STATE:
            getattr(self, name)[rows] = getattr(other, name)
        self.steps = max(self.steps, other.steps)

    def set_params(self, params: ContourNetParams) -> None:
        """New parameters from the next step on; the oscillator state and mode are kept
        (a node's parameters may change while it runs)."""
        self.params = params
        self._scale = np.array([params.s1, params.s2])

    # -- parameters of the current mode ------------------------------------------------
    def mode_parameters(self):
        """(mu, omega) for each antenna's current mode: scalars when all antennas share a mode
        (always for the ROS node's one antenna, where every numpy call saved counts), else arrays."""
        p = self.params
        sampling = np.count_nonzero(self.sampling)      # count_nonzero: a fraction of .any()'s cost on small arrays
        if not sampling:
            return p.mu_searching, p.omega_searching
        if sampling == self.n:
            return p.mu_sampling, p.omega_sampling
        mu = np.where(self.sampling, p.mu_sampling, p.mu_searching)
        omega = np.where(self.sampling, p.omega_sampling, p.omega_searching)
        return mu, omega

    @property
    def mode(self) -> np.ndarray:
        return np.where(self.sampling, SAMPLING, SEARCHING)

    def velocity_command(self) -> np.ndarray:
        """(N, 2) velocities (s1 x, s2 y) for the current oscillator state."""
        velocity = np.empty((self.n, 2))        # np.stack's result times the scale, without its overhead
        np.multiply(self.x, self._scale[0], out=velocity[:, 0])
        np.multiply(self.y, self._scale[1], out=velocity[:, 1])
        return velocity

    # -- the step -----------------------------------------------------------------------
    def step(self, contact, normal=None) -> StepOutput:
        """Advance every antenna by one control period: ``respond`` then ``advance``.

        contact: (N,) booleans, the binary contact signal sensed this period.
        normal: optional (N, 2) surface normals in command (joint-velocity) space, used
            only where ``params.normal_phase`` is set and an event occurs; a row of NaN or
            zeros means "unknown" and falls back to the 180 degree forward.
        """
        out = self.respond(contact, normal)
        self.advance()
        return out

    def respond(self, contact, normal=None) -> StepOutput:
        """Steps 1-5 of the module docstring up to the velocity command; the oscillator is
        not yet advanced. A node publishes the command, then calls ``advance``, so the
        Euler step is not on the contact-to-command path."""
        p = self.params
        contact = np.asarray(contact)
        if contact.ndim == 0:               # one flag for every antenna
            contact = np.full(self.n, contact, dtype=bool)
        if contact.shape != (self.n,):
            raise ValueError(f'contact must have shape ({self.n},), got {contact.shape}')
        contact = contact.astype(bool)      # a copy: the caller's array stays theirs

        event = contact & ~self.in_contact
        self.in_contact = contact

        state_derivative = np.empty((self.n, 2))
        state_derivative.fill(np.nan)
        any_event = np.count_nonzero(event)
        if any_event:
            mu, omega = self.mode_parameters()
            dx, dy = hopf_derivative(self.x, self.y, p.gamma, mu, omega)
            state_derivative[event, 0] = dx[event]
            state_derivative[event, 1] = dy[event]

        stride = None
        if p.search_recovery:       # a step begun at a contact within the last period: its chord is the surface
            stride = event & (self.time_since_contact + p.dt < p.sampling_period)
        self.time_since_contact = np.where(contact, 0.0, self.time_since_contact + p.dt)
        self.sampling = contact | (self.sampling & (self.time_since_contact < self._sampling_lasts))

        if any_event:
            self._forward_phase(event, normal, stride)
        if p.search_recovery:
            self._turn_lost_circles()
            self.departure_heading = np.where(contact, self._heading(), self.departure_heading)
        return StepOutput(velocity=self.velocity_command(), event=event, state_derivative=state_derivative,
                          sampling=self.sampling.copy())

    @property
    def _sampling_lasts(self) -> float:
        """How long sampling mode lasts without contact: T_sampling, or, with search_recovery,
        at least until its last turn has had its period to find the surface."""
        p = self.params
        if not p.search_recovery:
            return p.t_sampling
        return max(p.t_sampling, (RECOVERY_FORWARDS + 1) * p.sampling_period)

    def _turn_lost_circles(self) -> None:
        """search_recovery: forward the phase of every antenna that has just completed another
        whole sampling period without contact (it is back at its last contact point)."""
        p = self.params
        period = p.sampling_period
        with np.errstate(invalid='ignore'):         # never touched: time since contact is inf
            periods = np.floor(self.time_since_contact / period)
            crossed = periods > np.floor((self.time_since_contact - p.dt) / period)
        turn = self.sampling & crossed & (periods >= 1) & (periods <= RECOVERY_FORWARDS)
        if np.count_nonzero(turn):
            c, s = np.cos(RECOVERY_FORWARD), np.sin(RECOVERY_FORWARD)
            x, y = self.x[turn], self.y[turn]
            self.x[turn], self.y[turn] = c * x - s * y, s * x + c * y
            self.recovery_forwards += turn

    def advance(self) -> None:
        """One forward-Euler step of every oscillator with its current mode's parameters."""
        p = self.params
        mu, omega = self.mode_parameters()
        self.x, self.y = hopf_euler_step(self.x, self.y, p.gamma, mu, omega, p.dt)
        self.steps += 1

    def _heading(self) -> np.ndarray:
        """Direction of each antenna's velocity command in command space."""
        return np.arctan2(self._scale[1] * self.y, self._scale[0] * self.x)

    def _aim(self, rows: np.ndarray, direction: np.ndarray, x: np.ndarray, y: np.ndarray):
        """(x, y) with the velocity of ``rows`` along ``direction`` (N, 2, command space), the
        amplitude kept; rows whose direction is unusable (zero, NaN) keep the given x, y."""
        # Velocity is (s1 x, s2 y): to move along d the state must point along d / s.
        state_direction = direction / self._scale
        norm = np.linalg.norm(state_direction, axis=1)
        usable = rows & np.isfinite(norm) & (norm > 1e-12)
        if not usable.any():
            return x, y, usable
        amplitude, _ = amplitude_and_phase(self.x, self.y)
        with np.errstate(invalid='ignore', divide='ignore'):
            unit = state_direction / norm[:, None]
        return (np.where(usable, amplitude * unit[:, 0], x), np.where(usable, amplitude * unit[:, 1], y),
                usable)

    def _forward_phase(self, event: np.ndarray, normal, stride) -> None:
        """Step 4 for the antennas with an event: 180 degrees, or the stride off the chord just
        walked (search_recovery), or along the sensed surface normal (normal_phase)."""
        new_x = np.where(event, -self.x, self.x)
        new_y = np.where(event, -self.y, self.y)
        if stride is not None and np.count_nonzero(stride):
            # A circular arc's chord points midway between its end headings (counter-clockwise);
            # the state has turned one Euler step beyond the last step that moved the probe.
            turned = np.mod(self._heading() - self.departure_heading - self.params.omega_sampling * self.params.dt,
                            2 * np.pi)
            leave = self.departure_heading + turned / 2 - STRIDE_ANGLE      # NaN before any contact: 180
            new_x, new_y, strode = self._aim(stride, np.stack([np.cos(leave), np.sin(leave)], axis=1),
                                             new_x, new_y)
            self.stride_forwards += strode
        if self.params.normal_phase and normal is not None:
            normal = np.asarray(normal, dtype=float)
            if normal.shape != (self.n, 2):
                raise ValueError(f'normal must have shape ({self.n}, 2), got {normal.shape}')
            new_x, new_y, _ = self._aim(event, normal, new_x, new_y)
        self.x, self.y = new_x, new_y
        self.phase_forwards += event
