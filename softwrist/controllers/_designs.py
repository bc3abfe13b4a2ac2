"""The shipped designs of the baselines at the two loops, as `make_controller` builds them.

Each baseline comes in two variants (issue 9): the **1 kHz** loop (dt = 1 ms, no delay, no
noise) and the **rig's loop** (`softwrist.RIG_DT` = 10 ms, `RIG_DELAY_TICKS` = 3 ticks of
delay, `RIG_NOISE_STD` = 0.2 mm of noise). They were designed on the full modal model of the
credible preset (`softwrist._design`, `output="deflection"`: the disc-5 deflection that
`softwrist.simulate` feeds its controllers) under Ms <= 2, GM >= 6 dB, PM >= 45 deg; the
searches take minutes, so their results are kept here with the margins they reached (measured
2026-12-15 with `softwrist._design.design_pid` / `design_lqg` / `design_smc`, seed 0):

| loop | design | gains | Ms | GM (dB) | PM (deg) | delay margin |
|---|---|---|---|---|---|---|
| 1 kHz | PID | kp 1.096 A/m, ki 71.27 A/(m s), kd 1.471 A s/m, tau_d 38.6 ms | 1.64 | 10.4 | 45.3 | 23.7 ms |
| rig | PID (`RIG_PID_DISC5` since 2026-12-24) | kp 0.8155, ki 7.480, kd 0.2048, tau_d 54.1 ms | 1.97 | 6.26 | 44.2 | 75.5 ms |
| rig | PID on the point 90 mm out (2026-12-24, shipped) | kp 2.8e-11, ki 18.78, kd 0.3856, tau_d 20.0 ms | 1.74 | 10.3 | 45.3 | 62.2 ms |
| 1 kHz | LQG | q_y 100, q_i 1e4, w 316.2, noise 0.05 mm | 1.56 | 11.4 | 47.1 | 58.4 ms |
| rig | LQG (robust, 2026-12-23; `RIG_LQG_DISC5` since 2026-12-24) | q_y 10, q_i 1000, w 100, noise 0.2 mm, 3 ticks | 1.31 | 14.3 | 80.3 | 133 ms |
| rig | LQG on the point 70 mm out (2026-12-24, shipped) | q_y 31.62, q_i 1000, w 3.16e-4, noise 0.253 mm, 3 ticks | 1.81 | 8.04 | 45.3 | 59.4 ms |
| 1 kHz | SMC (interior; `SMC_1KHZ_ZETA1` since 2026-12-25) | lam 3.033, eta 2.751 rad/s, switching 0.1 A, tau_d 36.3 ms | 1.63 | 10.8 | 45.4 | 24.0 ms |
| 1 kHz | SMC (interior), zeta 0.05, gamma 30 (2026-12-25, shipped) | lam 4.731, eta 7.204 rad/s, switching 0.1 A, tau_d 32.6 ms | 1.57 | 11.6 | 45.3 | 24.3 ms |
| rig | SMC (interior) | lam 1.293, eta 1.028 rad/s, switching 0.3 A, tau_d 1.0 s | 1.98 | 9.18 | 92.7 | (crossover 0.019 rad/s) |
| HIL | PID | kp 0.7547, ki 13.78, kd 0.3822, tau_d 44.8 ms | 1.98 | 10.1 | 44.7 | 11.7 ms |
| HIL, 200 Hz | PID, 4 ticks | kp 0.5728, ki 26.56, kd 0.5391, tau_d 38.5 ms | 1.98 | 12.7 | 43.0 | 6.9 ms |

The rig SMC is a weak design: the search ended on its `tau_d` bound (1 s) with the loop's
crossover at 0.019 rad/s, i.e. the interior's integral is too slow to matter and the switching
term does the work.

The **HIL** row is the loop of `softwrist rig sim` (`softwrist.hil`, `HIL_PID_DESIGNS`): 100 Hz
like the rig, but `HIL_DELAY_TICKS` = 2 ticks of delay, not 3: the emulated camera has no
exposure or USB latency, so a frame reaches the targets one tick later, and the plant sees the
firmware's positions (hence the tension) only at the status of each round trip, ramped
linearly over the next tick (~half a tick more; `softwrist.hil._bridge`). Designed the same way
(`design_pid(WristParams(), 0.01, 2, output="deflection")`, seed 0, 2026-12-15, 15 s). Its
slowest closed-loop poles are -0.97 +- 10.8j and -0.99 rad/s, so a 30 deg step settles in
~4.3 s in the pure simulation (the rig row's -0.52 rad/s takes ~8 s); the 2-tick design run
with 3 ticks still settles (4.9 s, 0.5 % overshoot), the 1-tick design (kp 1.43, ki 81.8) run
with 2 does not (86 % overshoot), which is why the HIL does not use it.

The **HIL at 200 Hz** (`softwrist rig sim --rate 200`; 2026-12-20) is designed for 4 ticks
(20 ms) of delay, `HIL_DESIGN_DELAY_TICKS`: the run is pipelined
(`softwrist_rig.runtime.RigRuntime(pipeline=True)`), so the plant sees a tick's targets at the
reply that the next tick collects, a tick later than at 100 Hz whenever the tick's work and
the 1.2-1.8 ms round trip together pass the 5 ms period, and the steppers' acceleration limit
lags a command that reverses. Designed the same way (`design_pid(WristParams(), 0.005, 4,
output="deflection")`, seed 0, 11 s); its refined phase margin, 43.0 deg, misses the 45 deg of
the search by 2.0 deg. Its slowest closed-loop poles are -1.24 +- 10.8j and -2.08 rad/s. The
2-tick design (kp 0.529, ki 97.1, kd 1.61, tau_d 24.9 ms; Ms 1.97, PM 45.3 deg, poles
-3.0 +- 8.5j) settles the pure simulation in 1.12 s but in the HIL overshot 27-75 % and
diverged in 2 of 6 runs: its derivative gain turns the camera's noise into target reversals
that the steppers (20000 steps/s^2) cannot follow.

**MRAC and the model-based law at the rig's loop** (2026-12-20). With their 1 kHz settings both
diverged on the *nominal* 30 deg step at the rig's loop (3 ticks of delay, 0.2 mm noise).
They were tuned by a grid search in the pure simulation on a design set of their own: the
nominal plant (ulnar and extension) and uniform spring scales 0.7 (ulnar) and 1.3
(extension), inside the end-to-end training's range and disjoint from the held-out set of
`softwrist compare --robust`; the figure of merit was the worst settling time, every case
settled and steady-state error under 1e-3 rad.

- MRAC (`MRAC_DESIGNS`): 96 points over the reference model `omega` 3-6 rad/s, `gamma` 2-20,
  `tau_d` 0.07-0.15 s and the leak `sigma` 0.002-0.05 1/s; 5 of the first 48 settled every
  case. Chosen: `omega` 5, `gamma` 5, `tau_d` 0.1 s, `sigma` 0.01 1/s: worst settling 2.03 s,
  worst steady-state error 9.2e-4 rad on the design set (`sigma` 0.05 left 4.5e-3 rad: the leak
  pulls the load gain back towards the nominal one). Held out (`compare --robust --loop rig`):
  diverged in 4 of 14 (the 0.3 kg payload and the 3 N push), against 13 before; no point of a
  second grid that added a 0.2 kg payload and the training's 2 N push to the design set
  settled those, nor did holding the gains within 0.25 A/m of nominal (docs/controllers.md).
  **Replaced 2026-12-24** by the law with its state-feedback gains held at their nominal
  matching values (`MRAC(adapt_feedback=False)`: only the reference gain and the load adapt),
  chosen on the wider design set of training-set cases only (the nominal plant, the 12 plants
  of `softwrist._design.design_set`, the training's 2 N push at 1.5 s and at 2 s; ulnar and
  extension 30 deg: 30 episodes, 6 s) by the most episodes settled, then the least worst
  settling, over `omega` 4-8 rad/s, `gamma` 2-10, `tau_d` 0.1-0.3 s, `sigma` 0.003-0.03 1/s:
  `omega` 6, `gamma` 6, `tau_d` 0.1 s, `sigma` 0.01 1/s. On that set it diverges in none and
  settles all 30 (worst 4.54 s, median 2.30 s, worst steady-state error 0.26 mm); the design
  above diverged in 12 and settled 17, and every neighbour of the choice (`omega` 5-6,
  `gamma` 5-6, `tau_d` 0.1-0.15 s) diverged in none. Nominal 30 deg steps: 2.00 s (ulnar) /
  2.17 s (extension), against 1.40 / 1.04 s. Held out (`compare --robust --loop rig`): diverged
  in none of 14 (was 4), but the 0.5x springs no longer settle in 5 s (the idle plane swings
  to 1.16 rad on the ulnar step) and the 0.3 kg payload's idle plane sags to 0.65 rad before
  it settles (`benchmarks/robust-2026-12-24-rig-mrac.md`).
- Model-based (`MODEL_DESIGNS`): until 2026-12-24 its feedback was the rig PID's full-model
  disc-5 design (`RIG_PID_DISC5`: the law regulated disc 5; the loop is the PID's: the
  feed-forward acts on the reference alone), and its feed-forward follows the
  target through a critically damped filter (`feedforward_omega` 4 rad/s, chosen from 3-8),
  the feedback acting on the deviation from that planned path. The raw step's feed-forward
  kicked the 5 %-damped first mode: 91 % overshoot, 7.6 s. Now nominal 1.63 s and 1.4 %;
  off-nominal the slow rig PID must integrate the feed-forward's error out: 5.7 s at 0.7x
  (25 % overshoot) and not settled in 6 s at 1.3x (1.5e-2 rad left). Held out: diverged in none
  of 14 (9 before), settled within 3 s in 1.
  Since 2026-12-24 (late) it regulates the rig PID's point, 90 mm out on the hand, with that
  point's PID as its feedback (`ModelBased(offset=0.09)`; the feed-forward is unchanged, the
  target angle's currents). On the orientation trim's design set (tau 0.5 s) it meets 10 of 12
  at every `feedforward_omega` of 3, 4, 5, 6 and 8 rad/s (the 2 N pushes settle in
  3.016-3.022 s), so 4 stays; held out after that, 8 of 14 (2 of 14 on disc 5;
  benchmarks/rig-point-networks-2026-12-24.md).

**The rig's LQG, chosen for the design set** (2026-12-23). The first rig design (q_y 31.62,
q_i 3162, w 1.0: the least nominal IAE of `design_lqg`; Ms 1.56, GM 10.3 dB, PM 56.9 deg) was
linearly *unstable* with every spring at 0.7 times nominal, inside the end-to-end training's
range (slowest closed-loop pole +0.30 1/s), and diverged on the held-out 0.5x springs. It is
replaced by `design_lqg(WristParams(), 0.01, 3, output="deflection", noise=2e-4,
robust_to=design_set(WristParams()))` (47 s): the same grid, choosing the least *worst*
linear settling of a reference step over the nominal plant and the 12 plants of
`softwrist._design.design_set` (training-set plants only: 0.7x, 1.3x, a 0.2 kg payload,
+-20 % per-spring patterns, seeded training draws), each loop required stable. Linear
settling (2 % band, s):

| design | nominal | worst of the design set | held out 0.5x | held out 1.5x | 0.3 kg |
|---|---|---|---|---|---|
| first (least nominal IAE) | 1.27 | unstable (2 of 12) | unstable | 2.33 | 2.32 |
| robust (shipped) | 1.95 | 3.08 | 8.0 (stable, slow) | 3.38 | 2.42 |

It buys stability off the nominal point with speed: on the held-out set at the rig's loop
(correction off) it diverged in none of 14 episodes (the first design: 2, both 0.5x), but its
deflection settling is slower (e.g. the 3 N push 4.6 s against 3.9 s); at
`--orientation-tau 0.5` likewise 0 against 2 diverged (benchmarks/robust-2026-12-23-rig-lqg.md).
The design-model scale was explored afterwards (the controller designed on 0.7-0.9x springs):
0.9x gives 2.34 s worst on the design set but is unstable at the held-out 0.5x; that look at
the held-out plants is why no such variant is shipped. That design is kept as `RIG_LQG_DISC5`.

**The rig's PID regulates a point on the hand too** (2026-12-24, 90 mm beyond disc 5, run as
`PointOutput(PID(...), 0.09)`). `softwrist._design.design_point_pid` makes `design_pid`'s
design (least nominal IAE under the margins) on each point of `POINT_OFFSETS` and keeps the
least worst linear settling over the nominal plant and the design set, under the same noise
bound (30 s):

| point (mm) | 0 | 30 | 50 | 70 | **90** | 110 |
|---|---|---|---|---|---|---|
| worst linear settling (s) | 8.00 (the horizon) | 5.51 | 2.83 | 1.96 | **1.92** | 1.94 |
| noise current (mA rms) | 0.9 | 1.1 | 1.7 | 4.0 | **4.8** | 4.8 |

The disc-5 PID settled the nominal linear step in 7.39 s; the point's in 1.04 s. Beyond 50 mm
the search drives `kp` to its floor and `tau_d` to its 20 ms bound: on the point the law is
integral plus filtered derivative. On the rig's nonlinear loop with `--orientation-tau 0.5`:
the design set of the orientation trim 10 of 12 (the 2 N pushes settle in 3.02 s), and the
held-out set, after the choice, 9 of 14 against 0 of 14
(benchmarks/rig-point-lqg-2026-12-24.md). It is the teacher of the rig's LM network
(`nn_lm_rig.eqx`, on the same point); `RIG_PID_DISC5` stays the teacher of the start of the
rig's end-to-end network (disc 5; `softwrist train --method e2e --rig`).

**The rig's LQG regulates a point on the hand** (2026-12-24, `output="point"`, 70 mm beyond
disc 5). Disc 5's deflection has a right-half-plane zero and shows mode 2 (107 rad/s) at 8
times mode 1's residue; through 30 ms of delay the disc-5 design could only stay slow (mode 1
damped at 0.16, mode 2 on the edge of stability at 0.5x springs). The camera gives the
marker's orientation as well as its position, so the loop can regulate any point on the
hand's axis: `softwrist._design.design_point_lqg` runs the robust search above for each
point of `POINT_OFFSETS` (0-110 mm), with the filter's noise that of the point (the
orientation's noise magnified by the offset) and a bound of 0.025 A on the rms current the
noise drives (without it the search chose 0.79 A rms at 70 mm, and the nonlinear loop
saturated), and keeps the least worst linear settling over the nominal plant and the design
set (about 3 min):

| point (mm) | 0 | 30 | 50 | **70** | 90 | 110 |
|---|---|---|---|---|---|---|
| worst linear settling (s) | 3.08 | 2.79 | 2.15 | **1.80** | 1.93 | 2.30 |
| noise current (mA rms) | 9.8 | 24.6 | 1.6 | **2.7** | 16.3 | 9.3 |

(0 mm is disc 5: the search gives the disc-5 design back.) Margins of the chosen loop: Ms
1.81, GM 8.04 dB, PM 45.3 deg, delay margin 59 ms (the disc-5 design's: 133 ms), mode 1's
closed-loop damping 0.38 (0.16). Nonlinear, at the rig's loop
with `--orientation-tau 0.5`, on the design set of the orientation trim (nominal, 0.7x, 1.3x,
0.2 kg, the 2 N push, a 15 % drift; both steps): 12 of 12 episodes meet both criteria, worst
angle settling 2.82 s (benchmarks/rig-point-lqg-2026-12-24.md).

(The rig PID's refined phase margin, 44.2 deg, misses the 45 deg that its coarse-grid search
enforced, by 0.8 deg.) A design is used when the controller is asked for that `dt`; at any other
`dt` the controllers fall back to their own first-mode designs (pole placement). The gains do
not follow `params`: they are the nominal design, which is the point of testing them off the
nominal plant (`softwrist compare --robust`).
"""

from __future__ import annotations

import math
from typing import Any

# the rig's loop of `softwrist._simulate` (RIG_DT, RIG_DELAY_TICKS; the simulator imports the
# controllers, so they are repeated here and tests/test_designs.py checks that they agree)
RIG_DT = 0.01
RIG_DELAY_TICKS = 3

#: the hardware-in-the-loop run's loop delay (ticks at RIG_DT; see the module docstring)
HIL_DELAY_TICKS = 2
#: the delay (ticks) each HIL design was made for, by dt (s; see the module docstring)
HIL_DESIGN_DELAY_TICKS: dict[float, int] = {RIG_DT: HIL_DELAY_TICKS, 0.005: 4}

__all__ = [
    "ADAPTIVE_DESIGNS",
    "ADAPTIVE_FF_DESIGNS",
    "HIL_DELAY_TICKS",
    "HIL_DESIGN_DELAY_TICKS",
    "HIL_PID_DESIGNS",
    "LQG_DESIGNS",
    "MODEL_DESIGNS",
    "MRAC_DESIGNS",
    "PID_DESIGNS",
    "RIG_LQG_DISC5",
    "RIG_PID_DISC5",
    "SMC_1KHZ_ZETA1",
    "SMC_DESIGNS",
    "SMC_REFERENCE_OMEGA",
    "design_for",
]

#: dt (s) -> PID gains (see the module docstring).
PID_DESIGNS: dict[float, dict[str, float]] = {
    1e-3: dict(kp=1.0955592222217287, ki=71.27189216424281, kd=1.471174722366462,
               tau_d=0.03862217114760044),
    RIG_DT: dict(kp=2.783249133069192e-11, ki=18.776493856659346, kd=0.38558954948513047,
                 tau_d=0.020000008174672984, offset=0.09),
}  # fmt: skip
#: The rig's PID before 2026-12-24 (disc 5's deflection; module docstring): still the teacher
#: of the start of the rig's end-to-end network (`softwrist train --method e2e --rig`, which
#: regulates disc 5).
RIG_PID_DISC5 = dict(kp=0.8155020013870201, ki=7.479892573777939, kd=0.2047992023891351,
                     tau_d=0.054095626048961586)  # fmt: skip
#: dt (s) -> PID gains for the HIL's loop, `HIL_DESIGN_DELAY_TICKS` of delay (module docstring).
HIL_PID_DESIGNS: dict[float, dict[str, float]] = {
    RIG_DT: dict(kp=0.7547244476204001, ki=13.779333559627911, kd=0.3822180245978209,
                 tau_d=0.0447966053404943),
    0.005: dict(kp=0.5727560725662807, ki=26.5581883602855, kd=0.5391160028095877,
                tau_d=0.03850725788258047),
}  # fmt: skip
#: dt (s) -> LQG weights, loop delay and output (see the module docstring).
LQG_DESIGNS: dict[float, dict] = {
    1e-3: dict(q_y=100.0, q_i=10000.0, w=316.22776601683796, noise=5e-5, delay=0,
               output="deflection"),
    RIG_DT: dict(q_y=31.622776601683796, q_i=1000.0000000000001, w=0.000316227766016838,
                 noise=0.0002533723166886973, delay=RIG_DELAY_TICKS, output="point",
                 offset=0.07),
}  # fmt: skip
#: The rig's LQG before 2026-12-24 (disc 5's deflection; module docstring), kept for comparison.
RIG_LQG_DISC5 = dict(q_y=10.0, q_i=1000.0, w=100.0, noise=2e-4, delay=RIG_DELAY_TICKS,
                     output="deflection")  # fmt: skip
#: dt (s) -> SlidingMode parameters (see the module docstring): `lam`, `eta` (rad/s), the
#: switching gain `k` (m/s^2) for a 0.1 A (1 kHz) or 0.3 A (rig: a thinner layer chatters with
#: the delay) switching amplitude, `tau_d` (s), `i_max` (m s); at 1 kHz the surface's damping
#: `zeta` and the model-error adaptation `gamma` (1/s) too. The 1 kHz design until 2026-12-25,
#: `SMC_1KHZ_ZETA1`, had `zeta` 1: its interior's integral (`ki/kp` 0.98 1/s) crawled, and it
#: met 2 of the 12 episodes of the design set (`benchmarks/smc-surface-2026-12-25.md`); the
#: shipped one was searched by `design_smc(WristParams(), 1e-3, output="deflection",
#: zeta=0.05)` (`ki/kp` 6.25 1/s) and `gamma` chosen on the same design set: 10 of 12.
SMC_DESIGNS: dict[float, dict[str, float]] = {
    1e-3: dict(lam=4.7313491983634, eta=7.2037823879531535, k=0.647738322718782,
               tau_d=0.0325623029197993, i_max=0.06025044534500366, zeta=0.05, gamma=30.0),
    RIG_DT: dict(lam=1.293072491101266, eta=1.0279284192968465, k=1.9432149681544912,
                 tau_d=0.9999135084371128, i_max=5.65304227161833),
}  # fmt: skip
#: The 1 kHz SMC before 2026-12-25 (`zeta` 1, no adaptation), kept for comparison.
SMC_1KHZ_ZETA1 = dict(lam=3.033217181389856, eta=2.7509422426545322, k=0.6477383227181638,
                      tau_d=0.036341465991935995, i_max=0.3838860799208539)  # fmt: skip
#: dt (s) -> the `omega` (rad/s) of the `SmoothedReference` that the registry's SMC follows at
#: that loop (none at 1 kHz). At the rig's loop the raw step drives the law, through its `y_d`,
#: `y_d'` and `2 lam e'` terms, from the first tick to the current limit, and with 3 ticks of
#: delay that sets the wrist moving faster than the layer can catch: on the held-out set the
#: 0.5x springs diverged in both directions. Chosen 2026-12-24 on a design set of training-set
#: cases only (the nominal plant, the 12 of `softwrist._design.design_set`, the training's 2 N
#: push for 0.3 s at 1.5 s and at 2 s; 30 deg ulnar and extension steps, 6 s: 30 episodes):
#: raw 0 diverged, 3 settled, median settling of those 5.97 s; omega 2 / 3 / 4 / 5 / 6 / 8: 0
#: diverged each, 5 / 5 / 5 / 5 / 5 / 4 settled, median 2.98 / 2.10 / 2.91 / 4.18 / 5.39 / 5.47 s
#: (`benchmarks/robust-2026-12-24-rig-smc.md`).
SMC_REFERENCE_OMEGA: dict[float, float] = {RIG_DT: 3.0}

#: dt (s) -> the online adaptation's settings (`AdaptiveNeuroController`: gain `gamma` 1/s,
#: reference model `omega` rad/s) on the shipped network of that loop. At the rig's loop the
#: 1 kHz settings (gamma 1, omega 5) diverged in 12 of the 14 held-out episodes (3 ticks of
#: delay); gamma 0.3 in 4, gamma 0.1 in none (measured 2026-12-15, `compare --robust --loop
#: rig`). omega 3 is the reference model the rig network was trained to follow.
#: Re-checked on 2026-12-23 on a design set of training-set cases only (nominal, every spring at
#: 0.7 and 1.3, a 0.2 kg payload, the training's 2 N push; ulnar and extension 30 deg), gains
#: 0.03-3, with the 1 kHz network trained with the margin term. The figure of merit was: no
#: divergence, the most episodes settled, then the least worst settling and mean tracking RMSE.
#: - rig: 0.1 again. 0.03 and 0.1 settle 9 of 10 (mean tracking RMSE 4.32e-3 and 4.24e-3 m);
#:   0.3 settles 6; 1 and 3 diverge in 7 and 10.
#: - 1 kHz: 1 again. Every gain up to 1 settles all 10; 1 has the least worst settling (2.80 s
#:   against 3.11-3.18 s) at a higher mean tracking RMSE (2.75e-3 against 2.35e-3-2.49e-3 m);
#:   3 diverges in 8. On this set no gain beats the fixed network's tracking RMSE (2.35e-3 m).
#:   Adaptation shows only off the training range (benchmarks/e2e-margin-2026-12-23.md).
ADAPTIVE_DESIGNS: dict[float, dict[str, float]] = {
    1e-3: dict(gamma=1.0, omega=5.0),
    RIG_DT: dict(gamma=0.1, omega=3.0),
}
#: dt (s) -> the trajectory (and the estimator's delay, ticks) of the registry's `nn_adaptive`
#: and `nn_ff` (`AdaptiveFeedforward` on the shipped `nn_e2e`, adaptation on and off). 1 kHz:
#: `FEEDFORWARD_REFERENCE` (10 rad/s, zeta 0.9, chosen for issue 9's nominal target). Rig:
#: critically damped 5 rad/s with the loop's 3 ticks of delay; on a design set of training-set
#: cases only (nominal, the 12 of `softwrist._design.design_set`, the training's 2 N push for
#: 0.3 s at 1.5 s and at 2 s; ulnar and extension 30 deg, 6 s: 30 episodes), adaptation on,
#: omega 3 / 5 / 8 all settled 30 of 30, median settling 2.05 / 2.39 / 3.02 s, mean RMSE
#: 6.4 / 5.2 / 4.5 mm (measured 2026-12-24): 5 is between the two.
ADAPTIVE_FF_DESIGNS: dict[float, dict[str, Any]] = {
    1e-3: dict(omega=10.0, zeta=0.9, delay=0),
    RIG_DT: dict(omega=5.0, zeta=1.0, delay=RIG_DELAY_TICKS),
}

#: dt (s) -> MRAC settings (see the module docstring). At 1 kHz, since 2026-12-25 (before: the
#: class defaults, 4 of the 12 design-set episodes met and 3 of the 14 held out): the reference
#: model at 10 rad/s, `gamma` 40, the leak 0.01 1/s, the state-feedback gains held at their
#: nominal matching values; chosen on the 12-episode design set of training-set cases
#: (`benchmarks/mrac-1khz-2026-12-25.md`) inside the plateau of points that met all 12.
MRAC_DESIGNS: dict[float, dict[str, Any]] = {
    1e-3: dict(omega=10.0, gamma=40.0, tau_d=0.05, sigma=0.01, adapt_feedback=False),
    RIG_DT: dict(omega=6.0, gamma=6.0, tau_d=0.1, sigma=0.01, adapt_feedback=False),
}
#: dt (s) -> the model-based law's settings at the rig's loop: the point of the rig's PID, its
#: gains as the feedback, and a filtered feed-forward (see the module docstring).
MODEL_DESIGNS: dict[float, dict] = {
    RIG_DT: dict(
        gains={k: v for k, v in PID_DESIGNS[RIG_DT].items() if k != "offset"},
        feedforward_omega=4.0,
        offset=PID_DESIGNS[RIG_DT]["offset"],
    ),
}


def design_for(table: dict, dt: float) -> Any:
    """The entry of `table` for the loop period `dt` (s) (a copy where it is a dict), or None."""
    for key, value in table.items():
        if math.isclose(key, dt, rel_tol=1e-9):
            return dict(value) if isinstance(value, dict) else value
    return None
