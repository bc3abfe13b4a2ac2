"""`softwrist train`: reproduce the shipped neuro-controller weights.

- `--method lm` (default): PID data set (`softwrist.training.make_pid_dataset`, `--seed`) ->
  trainlm-like Levenberg-Marquardt (`softwrist.training.fit_lm`) -> `<out>/nn_lm.eqx`.
- `--method adam`: the same data, the optax Adam baseline -> `<out>/nn_adam.eqx`.
- `--method e2e`: the LM weights (`<out>/nn_lm.eqx` if present, else trained first) -> end to
  end through the plant (`softwrist.training.train_e2e`) -> `<out>/nn_e2e.eqx`, checkpointing to
  `<out>/e2e_checkpoint.eqx` (a killed run resumes from it; deleted on success).

`--rig` trains the variant for the rig's loop (`RIG_DT` = 10 ms; every tick of the data kept):

- `--method lm` / `adam`: the data set comes from the rig loop's shipped PID, which regulates
  the point 90 mm beyond disc 5 on the hand (`PID_DESIGNS[RIG_DT]`, its `offset`), and the
  network regulates that point too (`NeuroController.offset`; `nn_lm_rig.eqx`, the shipped
  `nn` / `nn_lm` of the rig's loop);
- `--method e2e`: starts from the network of the rig loop's disc-5 PID (`RIG_PID_DISC5`,
  `<out>/nn_lm_rig_disc5.eqx`, trained first if absent) and trains it end to end with the
  rig's 3 ticks of delay and 0.2 mm of marker noise in every episode (`nn_e2e_rig.eqx`, the
  shipped `nn_e2e` of the rig's loop, which `nn_ff` and `nn_adaptive` wrap: their
  feed-forward is disc 5's). End to end on the point was tried and lost to the LM network
  (benchmarks/rig-point-networks-2026-12-24.md).

`--out softwrist/data` overwrites the shipped files.

`--quick` shrinks everything for CI (8 episodes of 3 s, the data set of `softwrist reproduce
--quick`; 50 LM epochs, 300 Adam epochs, 10 e2e steps of 4 short episodes). `--json` prints `{"method", "R_all", "R_train", "R_val", "R_test", "epochs",
"seconds", "weights"}` (and for e2e `"loss_first"`, `"loss_last"`, `"metrics_before"`,
`"metrics_after"`: `softwrist._compare.episode_metrics` of the nominal 30 deg ulnar step). The
default `--out` is the current directory; `--out softwrist/data` overwrites the shipped files.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time

from ..training._e2e import SHIPPED_MARGIN_WEIGHT
from ._common import CLIError, bounded, integer, writable_folder

__all__ = ["register", "run"]


def register(sub) -> argparse.ArgumentParser:
    parser = sub.add_parser("train", help="train the neuro-controller (lm, adam, e2e)")
    add_arguments(parser)
    parser.set_defaults(func=run)
    return parser


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of `softwrist train`."""
    parser.add_argument(
        "--method", choices=("lm", "adam", "e2e"), default="lm", help="training method (default lm)"
    )
    parser.add_argument(
        "--features",
        choices=("pid", "error"),
        default="pid",
        help="network inputs: pid = (error, integral, derivative), error = the paper's error alone",
    )
    parser.add_argument("--quick", action="store_true", help="tiny run for CI (seconds)")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    parser.add_argument("--out", default=".", metavar="DIR", help="output directory (default .)")
    parser.add_argument(
        "--seed",
        type=integer("--seed", 0, 2**31 - 1),
        default=0,
        help="data set and initialisation seed (default 0)",
    )
    parser.add_argument(
        "--steps",
        type=integer("--steps", 1, 10**7),
        default=None,
        help="e2e Adam steps (default 300; --quick 10)",
    )
    parser.add_argument(
        "--margin-weight",
        type=bounded("--margin-weight", 0.0, 1e6),
        default=None,
        metavar="W",
        help="e2e: also penalise the peak sensitivity of the network's linearised loop above "
        "2 at the nominal poses' holding currents, with this weight (E2EConfig.margin_weight; "
        f"default {SHIPPED_MARGIN_WEIGHT:g} at 1 kHz, as the shipped nn_e2e was trained; 0 with "
        "--rig, as the shipped nn_e2e_rig was; 0 turns it off)",
    )
    parser.add_argument(
        "--save-dataset", action="store_true", help="also write <out>/pid_dataset.npz/.json"
    )
    parser.add_argument(
        "--rig",
        action="store_true",
        help="train for the rig's loop (RIG_DT = 10 ms): the data from the rig loop's shipped PID "
        "design, end to end with its 3 ticks of delay and 0.2 mm of noise; writes "
        "nn_lm_rig.eqx / nn_e2e_rig.eqx",
    )
    parser.add_argument(
        "--params",
        metavar="FILE",
        default=None,
        help="train on this wrist (a parameter JSON, e.g. from softwrist identify --out) instead "
        "of the built-in one",
    )


def _bar(total, desc, enabled):
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, disable=not enabled, leave=False, file=sys.stderr)


def _nominal_metrics(controller, params, loop):
    from .._episode import episode_metrics
    from .._simulate import make_scenario, simulate, step_reference

    ref = step_reference("ulnar", 30.0, dt=controller.dt)
    res = simulate(params, controller, make_scenario(ref, **loop["measurement"]), throw=False)
    return episode_metrics(res, 0)


def _loop(rig: bool, params, e2e: bool = False) -> dict:
    """The loop a network is trained for: its period, the data set's PID, the point it
    regulates and the stride, the measurement (delay, noise) of its end-to-end episodes and the
    suffix of its files and the file of the end-to-end training's start."""
    from .._simulate import RIG_DELAY_TICKS, RIG_DT, RIG_NOISE_STD
    from ..controllers import PID
    from ..controllers._designs import PID_DESIGNS, RIG_PID_DISC5

    if not rig:
        return {"dt": 1e-3, "pid": None, "offset": 0.0, "stride": 10, "measurement": {},
                "e2e": {}, "suffix": "", "start": "nn_lm.eqx"}  # fmt: skip
    gains = dict(PID_DESIGNS[RIG_DT])
    offset = gains.pop("offset")
    if e2e:  # the shipped nn_e2e_rig's start: the network of the disc-5 PID (module docstring)
        gains, offset = RIG_PID_DISC5, 0.0
    # stride 1 at 100 Hz keeps as many samples per episode as stride 10 at 1 kHz. End to end:
    # 6 s episodes (3 s do not show the slow tail that the 3-tick delay leaves) tracking a
    # slower reference model (3 rad/s, 2 % in ~1.9 s; 5 rad/s drove the network to ring),
    # chosen on the nominal step (benchmarks/training.md, "Rig-rate networks")
    return {
        "dt": RIG_DT,
        "pid": PID(params, dt=RIG_DT, **gains),
        "offset": offset,
        "stride": 1,
        "measurement": {"delay": RIG_DELAY_TICKS, "noise_std": RIG_NOISE_STD},
        "e2e": {"duration": 6.0, "reference_omega": 3.0},
        "suffix": "_rig",
        "start": "nn_lm_rig_disc5.eqx" if e2e else "nn_lm_rig.eqx",
    }


def run(args: argparse.Namespace) -> int:
    """Train and write the weights; print a summary (or JSON)."""
    from ..controllers import load_neuro_controller, save_neuro_controller
    from ..training import E2EConfig, fit_adam, fit_lm, make_pid_dataset, save_dataset, train_e2e

    bar_on = not args.json and sys.stderr.isatty()
    if args.method == "e2e" and args.features != "pid":
        raise CLIError(
            "--method e2e trains the 'pid'-feature network (error alone cannot remove steady-state error)"
        )
    from .._params import WristParams
    from ..identify import load_params_json

    params = WristParams() if args.params is None else load_params_json(args.params)
    out_params = {"params": args.params or "built-in"}
    writable_folder(args.out, "--out")
    os.makedirs(args.out, exist_ok=True)
    t0 = time.perf_counter()
    loop = _loop(args.rig, params, e2e=args.method == "e2e")
    suffix = loop["suffix"]
    out_params["dt"] = loop["dt"]
    # quick: reproduce --quick's data set size (one compiled closed loop for both)
    ds_kw = {"n_episodes": 8, "duration": 3.0} if args.quick else {}
    ds_kw.update(dt=loop["dt"], pid=loop["pid"], stride=loop["stride"], offset=loop["offset"])
    lm_kw = {"max_epochs": 50} if args.quick else {}
    out: dict = {"method": args.method, "features": args.features, **out_params}

    def supervised(method):
        ds = make_pid_dataset(seed=args.seed, params=params, **ds_kw)
        if args.save_dataset:
            save_dataset(os.path.join(args.out, "pid_dataset"), ds)
        total = lm_kw.get("max_epochs", 1000) if method == "lm" else (300 if args.quick else 3000)
        with _bar(total, method, bar_on) as bar:
            cb = lambda rec: (bar.update(1), bar.set_postfix(R=f"{rec['r_all']:.4f}"))
            if method == "lm":
                ctrl, hist = fit_lm(
                    ds, features=args.features, seed=args.seed, params=params, progress=cb, **lm_kw
                )
            else:
                ctrl, hist = fit_adam(ds, features=args.features, seed=args.seed, params=params, progress=cb,
                                      epochs=total)  # fmt: skip
        out.update(R_all=hist.r_all, R_train=hist.r_train, R_val=hist.r_val, R_test=hist.r_test,
                   epochs=hist.n_epochs, stop_reason=hist.stop_reason, n_samples=ds.n_samples)  # fmt: skip
        return ctrl

    if args.method in ("lm", "adam"):
        ctrl = supervised(args.method)
        name = "nn_lm.eqx" if args.method == "lm" else "nn_adam.eqx"
        if args.features == "error":
            name = name.replace(".eqx", "_error.eqx")
        name = name.replace(".eqx", f"{suffix}.eqx")
        path = os.path.join(args.out, name)
        save_neuro_controller(path, ctrl, note=f"softwrist train --method {args.method} --features {args.features} "
                              f"--seed {args.seed}{' --rig' if args.rig else ''}{' --quick' if args.quick else ''}; R_all = {out['R_all']:.6f}")  # fmt: skip
    else:
        lm_path = os.path.join(args.out, loop["start"])
        if os.path.exists(lm_path):
            start = load_neuro_controller(lm_path)
            if start.offset != loop["offset"] or abs(start.dt - loop["dt"]) > 1e-12:
                raise CLIError(
                    f"{lm_path}: a network of dt {start.dt} s and point offset {start.offset} m, "
                    f"but this loop's start has dt {loop['dt']} s and offset {loop['offset']} m; "
                    "move it away to train the start afresh"
                )
            out["start"] = lm_path
        else:
            start = supervised("lm")
            save_neuro_controller(
                lm_path,
                start,
                note=f"softwrist train --method e2e --seed {args.seed}"
                + (" --rig: the rig's disc-5 PID's data (RIG_PID_DISC5)" if args.rig else "")
                + "; the start of the end-to-end training",
            )
            out["start"] = "trained"
        cfg = (
            E2EConfig(steps=10, batch=4, duration=1.5, seed=args.seed)
            if args.quick
            else E2EConfig(seed=args.seed, steps=300)
        )
        if args.rig:  # the rig's measurement in every training episode
            cfg = dataclasses.replace(
                cfg, **loop["measurement"], **({} if args.quick else loop["e2e"])
            )
        margin = args.margin_weight
        if margin is None:
            margin = 0.0 if args.rig else SHIPPED_MARGIN_WEIGHT
        if margin > 0:
            cfg = dataclasses.replace(cfg, margin_weight=margin)
        if args.steps is not None:
            cfg = E2EConfig(
                **{**cfg.to_json(), "amplitude_deg": cfg.amplitude_deg, "steps": args.steps}
            )
        ckpt = os.path.join(args.out, f"e2e_checkpoint{suffix}.eqx")
        out["metrics_before"] = _nominal_metrics(start, params, loop)
        with _bar(cfg.steps, "e2e", bar_on) as bar:

            def cb(rec):
                bar.n = rec["step"]
                bar.set_postfix(loss=f"{rec['loss']:.4f}")
                bar.refresh()

            ctrl, hist = train_e2e(start, params, config=cfg, checkpoint=ckpt, progress=cb)
        path = os.path.join(args.out, f"nn_e2e{suffix}.eqx")
        save_neuro_controller(path, ctrl, note=f"softwrist train --method e2e --seed {args.seed}"
                              f"{' --rig' if args.rig else ''}{' --quick' if args.quick else ''}"
                              f" --margin-weight {cfg.margin_weight:g}; {cfg.steps} steps from {out['start']}")  # fmt: skip
        os.remove(ckpt)
        out.setdefault("R_all", None)  # LM weights loaded, not trained here
        out.update(loss_first=float(hist.loss[0]), loss_last=float(hist.loss[-1]), epochs=cfg.steps,
                   resumed_from=hist.resumed_from, metrics_after=_nominal_metrics(ctrl, params, loop))  # fmt: skip
    out["seconds"] = time.perf_counter() - t0
    out["weights"] = path
    if args.json:
        print(json.dumps(out, indent=2, allow_nan=False))
    else:
        for k, v in out.items():
            print(f"  {k:16s} {v}")
    return 0
