"""``artuv-bench``: a thin command line over the library."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path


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
    if args.backend:
        overrides["unwrap"] = {"backend": args.backend}
    cfg = load_config(config, overrides)
    out = Path(args.out)
    source = args.source
    if source is None:
        from .embedded import write_embedded
        source = str(write_embedded(out / "embedded-source"))
        print(f"no SOURCE given: curating the embedded default corpus ({source})")
    summary = curate(source, out, cfg, jobs=args.jobs, force=args.force, kind=args.kind,
                     manifest=args.manifest, root=args.root, progress=not args.quiet)
    card = write_card(out, summary, cfg, str(source))
    print(_summary_table(summary))
    print(f"\nfinal dataset: {card['final']['islands']} islands from {card['final']['objects']} objects "
          f"-> {out / 'dataset'}  (card: {out / 'dataset_card.md'})")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="artuv-bench", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)
    c = sub.add_parser("curate", help="artist-UV meshes -> an ArtUV-200K-style island dataset")
    c.add_argument("source", nargs="?", help="folder, Objaverse tree, Objaverse-XL table or 3D-FUTURE tree "
                   "(default: the embedded corpus)")
    c.add_argument("--out", required=True, help="output folder (resumed if it exists)")
    c.add_argument("--config", help="pipeline TOML (default: pipelines/artuv200k.toml)")
    c.add_argument("--jobs", type=int, default=1, help="worker processes (joblib loky)")
    c.add_argument("--force", action="store_true", help="redo every stage instead of resuming")
    c.add_argument("--kind", default="auto", choices=["auto", "folder", "objaverse", "objaverse-xl", "3d-future"])
    c.add_argument("--manifest", help="CSV with file,sha256[,license] to verify a folder source against")
    c.add_argument("--root", help="where an Objaverse-XL table's files live (default: beside the table)")
    c.add_argument("--shard-size", type=int, help="objects per shard (overrides the config)")
    c.add_argument("--backend", choices=["blender", "slim"], help="unwrap backend (overrides the config)")
    c.add_argument("--quiet", action="store_true", help="no progress bars")
    c.set_defaults(func=cmd_curate)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (FileNotFoundError, ValueError, RuntimeError) as exc:
        print(f"artuv-bench: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
