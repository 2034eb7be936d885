"""``artuv-bench``: a thin command line over the library."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .errors import MissingExtra


def _summary_table(summary: dict) -> str:
    head = f"{'stage':<8} {'rows':>7} {'ok':>7} {'dropped':>8} {'error':>6} {'cpu s':>8}  top reasons"
    lines = [head, "-" * len(head)]
    for name, s in summary.items():
        st = s["status"]
        top = sorted(s["reasons"].items(), key=lambda kv: -kv[1])[:4]
        lines.append(f"{name:<8} {s['rows']:>7} {st.get('ok', 0):>7} {st.get('dropped', 0):>8} "
                     f"{st.get('error', 0):>6} {s['seconds']:>8.2f}  " + ", ".join(f"{k}={v}" for k, v in top))
    return "\n".join(lines)


def cmd_curate(args) -> int:
    from .config import PIPELINES, load_config
    from .curate.card import write_card
    from .curate.runner import curate

    config = args.config or (PIPELINES / "artuv200k.toml")
    overrides = {}
    if args.shard_size:
        overrides["run"] = {"shard_size": args.shard_size}
    if args.unwrap_backend:
        overrides["unwrap"] = {"backend": args.unwrap_backend}
    for item in args.set or []:
        from .config import parse_override
        section, key, value = parse_override(item)
        overrides.setdefault(section, {})[key] = value
    cfg = load_config(config, overrides)
    out = Path(args.out)
    source = args.source
    try:
        if source is None:
            from .io.embedded import write_embedded
            source = str(write_embedded(out / "embedded-source"))
            print(f"no SOURCE given: curating the embedded default corpus ({source})")
        summary = curate(source, out, cfg, jobs=args.jobs, force=args.force, kind=args.kind,
                         manifest=args.manifest, root=args.root, progress=not args.quiet,
                         backend=args.backend, scheduler=args.scheduler, address=args.address)
        card = write_card(out, summary, cfg, str(source))
    except OSError as exc:  # a write outside the store (card, embedded corpus): one line, not a traceback
        if isinstance(exc, FileNotFoundError):
            raise
        from .io.store import StoreError, describe_os_error
        raise StoreError(describe_os_error(exc, exc.filename or out)) from exc
    print(_summary_table(summary))
    print(f"\nfinal dataset: {card['final']['islands']} islands from {card['final']['objects']} objects "
          f"-> {out / 'dataset'}  (card: {out / 'dataset_card.md'})")
    if args.gallery:
        from .publish.gallery import build_gallery
        print(f"gallery: {build_gallery(out)['index']}")
    return 0


def _data_root(arg: str | None) -> Path | None:
    import os
    root = arg or os.environ.get("ARTUV_BENCH_DATA") or ""
    return Path(root) if root else None


def cmd_evaluate(args) -> int:
    from .evaluation.benchmarks import custom, get_benchmark
    from .evaluation.evaluate import EvalConfig, evaluate
    from .evaluation.packer import PackSettings

    if args.benchmark == "custom":
        if not args.folder:
            raise ValueError("--benchmark custom needs --folder DIR")
        bench = custom(args.folder, protocol=args.protocol or "full")
    else:
        bench = get_benchmark(args.benchmark, **({"n": args.n} if args.benchmark != "fam" and args.n else {}))
    options = {}
    if args.weights:
        options["weights"] = str(Path(args.weights).resolve())
    if args.cmd:
        options["cmd"] = args.cmd
        options["timeout"] = args.timeout
    for kv in args.option or []:
        k, _, v = kv.partition("=")
        try:
            options[k] = json.loads(v)
        except json.JSONDecodeError:
            options[k] = v
    cfg = EvalConfig(args.method, bench, _data_root(args.data), out=Path(args.out), jobs=args.jobs,
                     timeout=args.timeout, memory_mb=args.memory_mb, seams=args.seams or "",
                     pack=PackSettings(packer=args.packer) if args.packer else None, options=options,
                     force=args.force,
                     retry_failed=None if args.retry_failed is None else tuple(args.retry_failed),
                     backend=args.backend, scheduler=args.scheduler, address=args.address,
                     metrics=tuple(args.metric or ()))
    rec = evaluate(cfg, progress=not args.quiet)
    c = rec["counts"]
    print(f"{args.method} on {bench.name} v{bench.version}: {c['ok']} ok, {c['failed']} failed, "
          f"{c['skipped']} already computed -> {rec['results']}")
    return 0 if c["failed"] == 0 else 1


def cmd_methods(args) -> int:
    from .evaluation.catalog import method_infos
    infos = method_infos()
    wn = max([4] + [len(m.name) for m in infos]) + 1
    wv = max([7] + [len(m.version) for m in infos]) + 1
    print(f"{'name':<{wn}} {'version':<{wv}} {'seams':<6} {'license':<18} reference")
    for m in infos:
        print(f"{m.name:<{wn}} {m.version:<{wv}} {'needs' if m.needs_seams else 'full':<6} {m.license:<18} {m.reference}")
    return 0


def cmd_benchmarks(args) -> int:
    from .evaluation.benchmarks import BENCHMARKS, get_benchmark, plugin_benchmarks
    for name in list(BENCHMARKS) + sorted(plugin_benchmarks()):
        try:
            b = get_benchmark(name)
        except Exception as exc:  # a broken plugin is listed with its failure, not a crash
            print(f"{name:<10} (plugin failed to load: {type(exc).__name__}: {str(exc)[:200]})")
            continue
        print(f"{b.name:<10} v{b.version:<8} {b.protocol:<12} {len(b.meshes):>4} meshes  main: {b.main_metric:<12} "
              f"packer: {b.packer:<16} {b.description}")
    print("custom     (any folder: --benchmark custom --folder DIR [--protocol full|given_seams])")
    return 0


def cmd_train(args) -> int:
    over = {k: v for k, v in (("steps", args.steps), ("batch_size", args.batch_size), ("lr", args.lr)) if v is not None}
    common = dict(data=args.data, out=args.out, model=args.config, seed=args.seed, device=args.device,
                  progress=not args.quiet, max_seconds=60.0 * args.max_minutes, threads=args.threads, **over)
    if args.model == "artuv":
        from .models.artuv.train import TrainConfig, train
        if args.pool:
            common["pool"] = args.pool
        if args.init_from:
            common["init_from"] = args.init_from
        if args.val_pool is not None:
            common["val_pool"] = args.val_pool
        if args.augment:
            common["augment"] = args.augment
        if args.model_set:
            over_m = {}
            for kv in args.model_set:
                k, sep, v = kv.partition("=")
                if not sep:
                    raise ValueError(f"--model-set {kv!r}: give KEY=VALUE, e.g. w_silhouette=0")
                try:
                    over_m[k.strip()] = json.loads(v)
                except json.JSONDecodeError:
                    over_m[k.strip()] = v
            common["model_overrides"] = over_m
        if args.loss_shares:
            pairs = [item.partition("=") for item in args.loss_shares.split(",") if item.strip()]
            if any(not sep for _, sep, _ in pairs):
                raise ValueError(f"--loss-shares {args.loss_shares!r}: give TERM=SHARE,... (recon, silhouette, "
                                 "distortion, overlap)")
            common["loss_shares"] = {k.strip(): float(v) for k, _, v in pairs}
    else:
        from .models.seamgpt.train import TrainConfig, train
    summary = train(TrainConfig(**common))
    print(f"{args.model} {args.config}: {summary['steps_done']} steps -> {Path(args.out) / 'model.pt'}")
    return 0


def cmd_gallery(args) -> int:
    from .publish.gallery import build_gallery

    g = build_gallery(Path(args.run), args.out, rejected_per_reason=args.rejected_per_reason,
                      max_kept=args.max_kept, seed=args.seed)
    print(f"gallery: {g['kept_shown']} of {g['kept']} kept and {g['rejected_shown']} of {g['rejected']} rejected "
          f"shown -> {g['index']}")
    return 0


def cmd_leaderboard(args) -> int:
    from .publish.leaderboard import build

    written = build(Path(args.results), Path(args.out), report=not args.no_report, report_meshes=args.report_meshes,
                    gallery=Path(args.gallery) if args.gallery else None)
    for bench, path in written.items():
        print(f"{bench}: {path}")
    if not written:
        print(f"no results under {args.results}")
        return 1
    return 0


def cmd_download(args) -> int:
    """0 when every file is present and verified, 1 when any failed."""
    from .io.download import download, plan

    if args.dry_run:
        rows = plan(args.sets, manifest=args.manifest, base_url=args.base_url)
        bad = 0
        for r, url, why in rows:
            print(f"{r['file']}\t{url or 'UNAVAILABLE: ' + why}")
            bad += bool(why)
        print(f"{len(rows)} files, {bad} without a usable source", file=sys.stderr)
        return 1 if bad else 0
    summary = download(args.sets, args.out, manifest=args.manifest, base_url=args.base_url, jobs=args.jobs,
                       retries=args.retries, backoff=args.backoff, timeout=args.timeout,
                       progress=not args.quiet)
    print(summary.format())
    return 0 if summary.ok else 1


def add_download_parser(sub) -> argparse.ArgumentParser:
    from .io.download import BASE_URL_ENV, DATA_ENV, DEFAULT_BASE_URL, SET_HELP, SETS

    d = sub.add_parser(
        "download", help="fetch the benchmark's public meshes from their pinned GitHub sources",
        description="Fetch the files of a set from the repositories and commits that the shipped manifests "
                    "name, verify each sha256 and lay them out as a data root.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="sets:\n" + "\n".join(f"  {n:<12} {SET_HELP.get(n, '')}" for n in SETS)
               + "\n\nexamples:\n  artuv-bench download fam base-meshes --out data\n"
                 "  artuv-bench download realistic --out data\n"
                 "  artuv-bench download all --dry-run")
    d.add_argument("sets", nargs="+", choices=list(SETS), metavar="SET",
                   help=f"one or more of: {', '.join(SETS)}")
    d.add_argument("--out", help=f"data root to write (default: ${DATA_ENV} if set, else ./data)")
    d.add_argument("--jobs", type=int, default=4, help="parallel downloads (default: 4)")
    d.add_argument("--base-url", help=f"replaces {DEFAULT_BASE_URL} (default: ${BASE_URL_ENV} if set)")
    d.add_argument("--retries", type=int, default=3, help="extra attempts on transient errors (default: 3)")
    d.add_argument("--backoff", type=float, default=1.0,
                   help="seconds before the first retry, doubled each time (default: 1)")
    d.add_argument("--timeout", type=float, default=60.0, help="socket timeout in seconds (default: 60)")
    d.add_argument("--manifest", help="CSV to use instead of the shipped manifests")
    d.add_argument("--dry-run", action="store_true", help="list the URLs and problems; fetch nothing")
    d.add_argument("--quiet", action="store_true", help="no progress bar")
    d.set_defaults(func=cmd_download)
    return d


def _engine_args(p: argparse.ArgumentParser) -> None:
    """--backend/--scheduler/--address: where the shards (curate) or meshes (evaluate) run; docs/scaling.md."""
    p.add_argument("--backend", default="loky", choices=["loky", "dask", "ray"],
                   help="execution engine (default loky: this machine); dask or ray use a cluster")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="Dask scheduler to use, e.g. tcp://10.0.0.5:8786 (--backend dask; default: a local cluster)")
    p.add_argument("--address", metavar="ADDRESS",
                   help="Ray cluster to join, e.g. 10.0.0.5:6379 or auto, or local to start a local instance, which listens "
                        "on all interfaces (--backend ray; docs/scaling.md)")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="artuv-bench", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)
    c = sub.add_parser("curate", help="artist-UV meshes -> an ArtUV-200K-style island dataset")
    c.add_argument("source", nargs="?", help="folder, Objaverse tree, Objaverse-XL table or 3D-FUTURE tree "
                   "(default: the embedded corpus)")
    c.add_argument("--out", required=True, help="output folder (resumed if it exists)")
    c.add_argument("--config", help="pipeline TOML (default: artuv_bench/pipelines/artuv200k.toml, installed with the package)")
    c.add_argument("--jobs", type=int, default=1,
                   help="worker processes (loky), or the size of a local Dask/Ray cluster when one is started")
    c.add_argument("--force", action="store_true", help="redo every stage instead of resuming")
    c.add_argument("--kind", default="auto", choices=["auto", "folder", "objaverse", "objaverse-xl", "3d-future"])
    c.add_argument("--manifest", help="CSV with file,sha256[,license] to verify a folder source against")
    c.add_argument("--root", help="where an Objaverse-XL table's files live (default: beside the table)")
    c.add_argument("--shard-size", type=int, help="objects per shard (overrides the config)")
    c.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE",
                   help="override one config value (TOML syntax), e.g. --set unwrap.iterations=100; repeatable")
    c.add_argument("--unwrap-backend", choices=["blender", "slim"], help="unwrap backend (overrides unwrap.backend)")
    _engine_args(c)
    c.add_argument("--quiet", action="store_true", help="no progress bars")
    c.add_argument("--gallery", action="store_true", help="also write the HTML gallery (OUT/gallery/index.html)")
    c.set_defaults(func=cmd_curate)

    e = sub.add_parser("evaluate", help="run an unwrapper on a benchmark and write results")
    e.add_argument("--method", required=True, help="built-in name, plugin name, 'module:factory', or 'cmd'")
    e.add_argument("--benchmark", required=True,
                   help="fam, artuv, artuv-real, custom (with --folder), or a plugin's (artuv-bench benchmarks)")
    e.add_argument("--out", default="results", help="results folder (default: results/)")
    e.add_argument("--data", help="data root (default: $ARTUV_BENCH_DATA)")
    e.add_argument("--jobs", type=int, default=1, help="meshes evaluated at once")
    e.add_argument("--timeout", type=float, default=600.0, help="seconds per mesh before the worker is killed")
    e.add_argument("--memory-mb", type=int, default=16000, help="address-space limit of a worker (0: none)")
    e.add_argument("--metric", action="append", metavar="MODULE:OBJECT",
                   help="an extra metric (repeatable; docs/extending.md); entry points of artuv_bench.metrics are "
                        "always measured")
    e.add_argument("--seams", help="seam provider for seam-needing methods on fam (default: xatlas)")
    e.add_argument("--packer", choices=["xatlas", "blender-concave"], help="common packer (default: per benchmark)")
    e.add_argument("--cmd", help="external command for --method cmd, e.g. \"tool {input} {output}\"")
    e.add_argument("--option", action="append", help="method option KEY=VALUE (JSON values), repeatable")
    e.add_argument("--weights", help="checkpoint for a model method (artuv, seamgpt seams): same as --option weights=PATH")
    e.add_argument("--n", type=int, help="artuv benchmark size (default 100)")
    e.add_argument("--folder", help="meshes of a custom benchmark")
    e.add_argument("--protocol", choices=["full", "given_seams"], help="custom benchmark protocol")
    e.add_argument("--force", action="store_true", help="recompute meshes that already have results")
    e.add_argument("--retry-failed", nargs="*", metavar="REASON",
                   help="recompute meshes whose result failed (only these reasons, if given)")
    _engine_args(e)
    e.add_argument("--quiet", action="store_true")
    e.set_defaults(func=cmd_evaluate)

    t = sub.add_parser("train", help="train a reference model (artuv, seamgpt) on a curated folder")
    t.add_argument("model", nargs="?", default="artuv", choices=["artuv", "seamgpt"])
    t.add_argument("--data", required=True, help="curated folder (artuv-bench curate --out ...)")
    t.add_argument("--config", default="small", choices=["small", "paper"], help="model size")
    t.add_argument("--out", required=True, help="run folder (resumed from its last.pt if present)")
    t.add_argument("--steps", type=int, help="optimiser steps (default: per model)")
    t.add_argument("--batch-size", type=int)
    t.add_argument("--lr", type=float)
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--device", default="auto", help="auto (CUDA when present), cpu, cuda, cuda:1, ...")
    t.add_argument("--max-minutes", type=float, default=0.0, help="stop cleanly (with a checkpoint) after this")
    t.add_argument("--threads", type=int, default=0, help="torch CPU threads (0: torch's default)")
    t.add_argument("--loss-shares", metavar="TERM=SHARE,...",
                   help="artuv: calibrate the loss weights so each term has this share of the loss at "
                        "initialisation, e.g. recon=0.5,silhouette=0.25,distortion=0.25 (default: the paper's weights)")
    t.add_argument("--pool", help="artuv: dataset (kept islands, default), scored (all scored), or "
                   "dataset+identity[:R] (kept islands plus R times as many islands Minimum Stretch already gets right)")
    t.add_argument("--init-from", metavar="CURATED",
                   help="artuv: take the input UVs from this curated folder's unwrap table (same source; e.g. "
                        "a curation at Blender's 10 iterations, what --method artuv starts from)")
    t.add_argument("--val-pool", help="artuv: pool of the validation objects' islands (default: scored, every "
                   "island; '' for the training pool)")
    t.add_argument("--augment", choices=["auto", "quarter", "rotation", "none"],
                   help="artuv: augmentation (default auto: quarter turns for the canonical frame)")
    t.add_argument("--model-set", action="append", metavar="KEY=VALUE",
                   help="artuv: override one model/loss config value (JSON), e.g. w_silhouette=0 for the "
                        "ablation without the silhouette loss, raster_resolution=64, frame=input; repeatable")
    t.add_argument("--quiet", action="store_true")
    t.set_defaults(func=cmd_train)

    lb = sub.add_parser("leaderboard", help="results -> tables and the visual report")
    lb.add_argument("--results", default="results")
    lb.add_argument("--out", default="leaderboards")
    lb.add_argument("--no-report", action="store_true", help="tables only, no HTML report")
    lb.add_argument("--report-meshes", type=int, default=12, help="meshes per benchmark in the visual report")
    lb.add_argument("--gallery", metavar="DIR", help="a curation gallery (artuv-bench gallery) the report links to")
    lb.set_defaults(func=cmd_leaderboard)

    g = sub.add_parser("gallery", help="a curation run -> a static HTML gallery of kept and rejected islands")
    g.add_argument("run", metavar="DIR", help="curation run folder (artuv-bench curate --out DIR)")
    g.add_argument("--out", help="output folder (default: DIR/gallery)")
    g.add_argument("--rejected-per-reason", type=int, default=12, help="rejected cards shown per reason")
    g.add_argument("--max-kept", type=int, default=600, help="kept cards shown at most (a sample beyond)")
    g.add_argument("--seed", type=int, default=0, help="seed of the deterministic samples")
    g.set_defaults(func=cmd_gallery)

    sub.add_parser("methods", help="list the unwrappers").set_defaults(func=cmd_methods)
    sub.add_parser("benchmarks", help="list the benchmarks").set_defaults(func=cmd_benchmarks)
    add_download_parser(sub)
    return p


def _terminate_as_interrupt() -> None:
    """SIGTERM unwinds like Ctrl-C, so engines shut their workers down (a plain SIGTERM ended the
    parent and left loky's workers computing, re-parented to init)."""
    import signal
    import threading

    if threading.current_thread() is threading.main_thread():
        def handler(signum, frame):
            raise KeyboardInterrupt(f"signal {signum}")
        signal.signal(signal.SIGTERM, handler)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    _terminate_as_interrupt()
    try:
        return args.func(args)
    except (OSError, ValueError, RuntimeError, MissingExtra) as exc:
        print(f"artuv-bench: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        print(f"artuv-bench: interrupted ({exc or 'Ctrl-C'}); workers stopped, finished work is kept: "
              "rerun the same command to resume", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
