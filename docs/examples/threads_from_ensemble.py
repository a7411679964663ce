"""Write the first members of an ensemble as one multi-thread scene (``[[threads]]``).

    python docs/examples/threads_from_ensemble.py scenarios/mixing/cellular_periodic.toml \\
        --members 50 --name mixing_cellular_periodic_50 --every 0.01 \\
        > scenarios/mixing/cellular_periodic_50.toml

Member ``i`` gets the inputs ``filament ensemble`` draws for it (the same seed and draw
table, so the same skeins as members 0..n-1 of the ensemble run), as the thread
``s<i>``. With ``--ran-to-end DIR/ensemble.csv`` the members whose ensemble run stopped
early (a status other than ``t_end`` or ``depleted``) are skipped and the next ones
taken instead: the threads of one scene share their steps, so one thread that cannot
go on stops them all. The ensemble scene's tables become the defaults every thread starts from;
its ``[ensemble]`` table is left out. Drawn keys must be ``thread.*``, ``tail.*`` or
``head.*`` values (the keys a thread entry may change).
"""
from __future__ import annotations

import argparse
import csv
import re

import filament
from filament.studies.ensemble import draw_members, parse_ensemble


def _toml_value(v) -> str:
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace('"', '\\"') + '"'
    return repr(float(v)) if isinstance(v, float) else str(v)


def threads_scene(path: str, members: int, name: str, every: float | None, description: str,
                  ran_to_end: str | None = None) -> str:
    scene = filament.load_scene(path)
    if ran_to_end:
        rows = list(csv.DictReader(open(ran_to_end)))
        keep = [int(r["member"]) for r in rows if r["status"] in ("t_end", "depleted")][:members]
        if len(keep) < members:
            raise SystemExit(f"error: only {len(keep)} members of {ran_to_end} ran to the end")
    else:
        keep = list(range(members))
    spec = parse_ensemble(scene, max(keep) + 1)
    every_draw = draw_members(spec)
    draws = [(i, every_draw[i]) for i in keep]
    text = open(path).read()
    # the tables before [ensemble] are the defaults of every thread
    text = re.split(r"^\[ensemble", text, flags=re.M)[0].rstrip() + "\n"
    text = re.sub(r'^name = ".*"$', f'name = "{name}"', text, count=1, flags=re.M)
    text = re.sub(r'^description = ".*"$', "description = " + _toml_value(description), text,
                  count=1, flags=re.M)
    text = re.sub(r'^dir = ".*"$', f'dir = "out/mixing/{name.removeprefix("mixing_")}"', text,
                  count=1, flags=re.M)
    if every is not None:
        text = re.sub(r"^every = .*$", f"every = {every!r}", text, count=1, flags=re.M)
    # the members are independent runs shown together: without contact, each thread is
    # its member exactly (with it, threads that meet would push each other)
    text += "[contact]\nenabled = false\n"
    width = len(str(max(keep)))
    for i, settings in draws:
        per_table: dict[str, list[str]] = {}
        for key, value in settings.items():
            table, _, field = key.partition(".")
            if table not in ("thread", "tail", "head") or "." in field:
                raise SystemExit(f"error: drawn key {key!r} is not a thread, tail or head value")
            if table == "thread" and field == "head_at" and len(value) == 2:
                value = [*value, 0.0]
            per_table.setdefault(table, []).append(f"{field} = {_toml_value(value)}")
        text += f'\n[[threads]]\nname = "s{i:0{width}d}"\n'
        for table, items in per_table.items():
            text += f"{table} = {{ {', '.join(items)} }}\n"
    return text


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("scene", help="an ensemble scene")
    p.add_argument("--members", type=int, default=50)
    p.add_argument("--name", required=True, help="name of the new scene")
    p.add_argument("--every", type=float, help="output.every of the new scene")
    p.add_argument("--description", default="", help="description of the new scene")
    p.add_argument("--ran-to-end", metavar="ENSEMBLE_CSV",
                   help="take only members that ran to the end in this ensemble.csv")
    a = p.parse_args(argv)
    print(threads_scene(a.scene, a.members, a.name, a.every, a.description, a.ran_to_end), end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
