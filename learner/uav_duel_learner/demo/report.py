"""What the demo's run means: the report from the bag, the policy file from the learner's checkpoint, the
final team judged in the core the way an opponent would, the printed figures and demo.json.

The final team is judged as in docs/RESULTS.md "Learners that fight": against the scripted pursuit pilot and
the random pilot, as red and (mirrored) as blue, greedy and sampled; the policy file records the flight mode
that wins more often against scripted blue (`evaluation.choose_flight`), and `make swarm` flies it so.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from uav_duel_sim.core.params import ArenaParams, uav_names

from ..evaluation import choose_flight, evaluate, play_side
from ..export import PolicyFile, export_policy, policy_metadata, read_checkpoint_policy
from ..node_core import latest_checkpoint
from ..opponents import actors_policy, file_policy, pilot_policy
from .run import DemoError
from .spec import DemoOptions, red_names

COMPARE_WINDOW = 50  # episodes at the start and at the end whose win rates are compared (from the bag)
EVAL_EPISODES = 400  # games per cell of the final evaluation, in the core
EVAL_SEED_OFFSET = 1  # evaluation spawns: the run's seed + 1 (not a training seed)
# Games a cell of the panel the final team plays (python -m uav_duel_learner.panel: 60 cells; 500 games there).
# Measured at load 13-14 on 2 cores (2026-12-22, the shipped MAPPO team): the panel at 100 games a cell 37 s;
# judge + baselines 154 s as they ran before (OpenBLAS threads spinning in this unpinned process), 22 s on one
# BLAS thread: the three together now take less than the two did. A cell's Wilson half-width is <= 0.10.
PANEL_GAMES = 100


def win_rates(wins: list[int], window: int = COMPARE_WINDOW) -> tuple[int, float, float]:
    """(k, win rate of the first k episodes, of the last k): k = window, or half the episodes if fewer."""
    k = min(window, len(wins) // 2) or len(wins)
    if not wins:
        return 0, float("nan"), float("nan")
    return k, sum(wins[:k]) / k, sum(wins[-k:]) / k


def export_from_checkpoint(
    run_dir: Path, opts: DemoOptions, params: ArenaParams
) -> tuple[Path, dict[str, Any]]:
    """The red actors of the learner's last checkpoint (its tensors: no learner is built) as a policy file,
    flown the way it wins against scripted blue; returns the file and that evaluation."""
    path = latest_checkpoint(run_dir / "checkpoints")
    if path is None:
        raise DemoError(f"the learner wrote no checkpoint into {run_dir / 'checkpoints'}")
    cp = read_checkpoint_policy(path)
    from uav_duel_agents.policy_file import NumpyActor

    actors = [NumpyActor(t, cp.features) for t in cp.actors]
    tau = 1.0  # MAPPO's policy itself; the MADDPG family's sampled flight: softmax(logits) as well
    flight, chosen_by = choose_flight(
        lambda greedy, t: actors_policy(actors, greedy=greedy, tau=t),
        pilot_policy("scripted", params), EVAL_EPISODES, opts.seed + EVAL_SEED_OFFSET, params, tau,
    )  # fmt: skip
    prov = {
        "source": "uav_duel_learner demo (the learner node's last checkpoint)",
        "command": opts.command,
        "seed": opts.seed,
        **cp.counters,
        "flight_chosen_by": {"opponent": "scripted", "episodes": EVAL_EPISODES, **chosen_by},
    }
    meta = policy_metadata(cp.algorithm, cp.policy_version, prov, cp.learner_config, params.to_dict(), flight)
    names = red_names()
    policy = PolicyFile(dict(zip(names, cp.actors, strict=True)), meta, cp.features)
    return export_policy(run_dir / "policy.safetensors", policy), chosen_by


def judge(policy: Path, params: ArenaParams, seed: int) -> dict[str, dict[str, float]]:
    """The final team against the scripted and the random pilot, as red and mirrored as blue, greedy and
    sampled (EVAL_EPISODES games each, in the core)."""
    out: dict[str, dict[str, float]] = {}
    for opp in ("scripted", "random"):
        for side in ("red", "blue"):
            for mode in ("greedy", "sample"):
                team = file_policy(
                    policy, greedy=(mode == "greedy"), mirrored=(side == "blue"), params=params
                )
                out[f"{opp}/{side}/{mode}"] = play_side(
                    team, pilot_policy(opp, params), side, EVAL_EPISODES, seed + EVAL_SEED_OFFSET, params
                )
    return out


def baselines(blue: str, seed: int, params: ArenaParams) -> dict[str, float]:
    """Win rates of the fixed red teams against a blue pilot, in the core (what a win rate is worth)."""
    opp = pilot_policy(blue, params)
    return {
        f"{name}_red": evaluate(
            pilot_policy(name, params), opp, EVAL_EPISODES, seed + EVAL_SEED_OFFSET, params
        )["win_rate"]
        for name in ("random", "idle", "scripted")
    }


def finish(opts: DemoOptions, run_dir: Path, figures: dict[str, Any]) -> dict[str, Any]:
    """Report from the bag, the policy file from the checkpoint, the judgement, demo.json; the figures."""
    from uav_duel_sim.bag import analyze

    bag, report = run_dir / "bag", run_dir / "report"
    try:
        rows = analyze.write_report(bag, report, COMPARE_WINDOW).rows
    except ValueError as e:
        raise DemoError(f"analyze {bag} failed: {e}") from None
    wins = [int(r["red_win"]) for r in rows]
    k, start, end = win_rates(wins)
    params = opts.params
    names = uav_names(params.n_red, params.n_blue)
    policy, flight_eval = export_from_checkpoint(run_dir, opts, params)
    from uav_duel_agents.policy_file import flight_of, load_policy, set_metadata

    pf = load_policy(policy)
    figures.update(
        policy_version=int(pf.metadata.get("policy_version", 0)),
        flight=flight_of(pf.metadata)[0],
        bag_episodes=len(rows),
        compare_window=k,
        win_rate_start=start,
        win_rate_end=end,
        win_rate_all=sum(wins) / len(wins) if wins else float("nan"),
        red_hits=sum(int(r[f"hits_{n}"]) for r in rows for n in names[: params.n_red]),
        blue_hits=sum(int(r[f"hits_{n}"]) for r in rows for n in names[params.n_red :]),
        load_average=os.getloadavg()[0],
        flight_evaluation=flight_eval,
    )
    if opts.baselines:
        from uav_duel_sim.threads import one_blas_thread

        from ..panel import metadata_entry, run_panel

        with one_blas_thread():  # this process is not pinned; its games' small matmuls are (panel.py)
            figures["final_team"] = judge(policy, params, opts.seed)
            figures["core_baselines"] = baselines(opts.blue or "random", opts.seed, params)
        if params == ArenaParams():  # the panel's teams are 3v3 in the paper's arena
            figures["panel"] = metadata_entry(run_panel(policy, PANEL_GAMES, opts.seed + EVAL_SEED_OFFSET))
            set_metadata(policy, "panel", figures["panel"])  # `make swarm` prints it
    (run_dir / "demo.json").write_text(json.dumps(figures, indent=1, default=str))
    print_figures(opts, run_dir, figures, bag, report, policy)
    figures["_paths"] = {"bag": bag, "report": report, "policy": policy}
    return figures


def print_figures(
    opts: DemoOptions, run_dir: Path, f: dict[str, Any], bag: Path, report: Path, policy: Path
) -> None:
    def rel(p: Path) -> str:
        """Relative to the working directory when under it (the README's runs/...), else absolute."""
        try:
            return str(p.resolve().relative_to(Path.cwd().resolve()))
        except ValueError:
            return str(p)

    n, k = f["bag_episodes"], f["compare_window"]
    print(f"\ndemo done ({f['reason']}): {f['episodes_seen']} episodes ({f['arena_steps']:,} arena-steps) in "
          f"{f['train_wall_s']:.0f} s of training (+{f['startup_s']:.0f} s start-up), load average "
          f"{f['load_average']:.1f} on {os.cpu_count()} CPUs")  # fmt: skip
    ft = f.get("final_team")
    if ft:

        def cell(key: str) -> str:
            c = ft[key]
            return f"{c['win']:.2f} ({c['hits']:.1f} hits - {c['opp_hits']:.1f})"

        print(f"  the final team ({f['flight']} flight) in the core, {EVAL_EPISODES} games each: vs scripted as red "
              f"{cell('scripted/red/' + f['flight'])}, as blue {cell('scripted/blue/' + f['flight'])}; vs random as "
              f"red {cell('random/red/' + f['flight'])}")  # fmt: skip
        print(
            "    (win rate, then its hits - the opponent's per episode; greedy and sampled, both sides: demo.json)"
        )
    if f.get("panel"):
        from uav_duel_agents.policy_file import panel_of

        print(f"  the final team's {panel_of({'panel': f['panel']})}")
    print(f"  recorded arenas ({n} episodes in the bag): red win rate first {k} episodes {f['win_rate_start']:.2f}"
          f"  ->  last {k} {f['win_rate_end']:.2f}; all arenas, last {f['training_recent_episodes']} episodes: win "
          f"{f['training_win_rate_recent']:.2f}, {f['training_red_hits_recent']:.1f} red hits per episode"
          + (f" (opponents phase {f['opponent_phase_final']})" if opts.on_policy else ""))  # fmt: skip
    b = f.get("core_baselines")
    if b:
        print(f"  for comparison vs {opts.blue or 'random'} blue in the core: random red {b['random_red']:.2f}, idle "
              f"(HOLD) red {b['idle_red']:.2f}, scripted red {b['scripted_red']:.2f}")  # fmt: skip
    c = f["learner_counters"]
    print(f"  throughput: {f['arena_steps_per_s']:,.0f} arena-steps/s, {f['updates_per_s']:.2f} learner updates/s "
          f"({f['learner_updates']} updates, {f['learner_env_steps']:,} arena-steps learned from, "
          f"{c.get('batches_lost', 0)} batches lost, {c.get('transitions_stale', 0)} stale, "
          f"{c.get('updates_skipped', 0)} updates written off)")  # fmt: skip
    flown = ", ".join(
        f"{a} {len(v)} versions (last v{v[-1] if v else 0})" for a, v in f["agent_versions_seen"].items()
    )
    print(f"  weights: red agents flew {flown}; the policy file holds v{f['policy_version']}")
    print(f"  bag:     {rel(bag)}")
    print(
        f"  report:  {rel(report)}/ (win_rate.png, uav_rewards.png, trajectory_*.png, episodes.csv, table.txt)"
    )
    print(
        f"  policy:  {rel(policy)}   fly it: python -m uav_duel_agents.fly --policy {rel(policy)} --blue scripted"
    )
    print(f"  figures: {rel(run_dir / 'demo.json')}")
