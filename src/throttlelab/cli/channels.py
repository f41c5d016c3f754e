"""Command ``channels``: a log's channels with unit, rate and length, and what a map maps.

Also the channel map of ``--channel``/``--map`` that ``identify`` and ``validate`` share
(:func:`log_map`). A thin facade over :mod:`throttlelab.logs`.
"""

from __future__ import annotations

import argparse
from typing import Any

from ._common import print_json

__all__ = ["cmd_channels", "log_checks", "log_map", "log_notes", "print_log_notes"]


def log_map(args: argparse.Namespace):
    """The :class:`~throttlelab.logs.ChannelMap` of ``--map`` and ``--channel`` (or None)."""
    from ..logs import channel_map

    return channel_map(getattr(args, "map", None), getattr(args, "channel", None) or ())


def _map_and_time(args: argparse.Namespace):
    """The map and its time entry; ``--channel time=NAME`` alone (no map) names the time
    vector of a MATLAB or CSV file to list, with no map to apply."""
    from ..logs.channels import parse_channel

    entries = getattr(args, "channel", None) or ()
    if entries and getattr(args, "map", None) is None:
        specs = [parse_channel(e) for e in entries]
        if all(s.role == "time" for s in specs):
            if len(specs) > 1:
                from ..logs import LogError

                raise LogError("--channel: time= given twice")
            return None, specs[0]
    cmap = log_map(args)
    return cmap, cmap.specs.get("time") if cmap else None


def log_checks(params: Any) -> dict[str, Any]:
    """The checks of a log against the valve it is fitted to or validated against: its
    supply, and the plausibility of current and sampling (units) for ``load_measurements``."""
    from ..logs.plausibility import LogPlausibility

    return {"supply_V": params.v_max, "plausibility": LogPlausibility.of(params)}


def _num(x: Any, fmt: str = ".6g") -> str:
    return "-" if x is None else format(x, fmt)


def cmd_channels(args: argparse.Namespace) -> int:
    """List the channels of a log; with a map, how it maps onto a measurement."""
    from ..logs import ReadOptions, map_log, read_log

    cmap, time = _map_and_time(args)
    log = read_log(
        args.file,
        ReadOptions(
            dbc=args.dbc, time=time.name if time else None, time_unit=time.unit if time else None
        ),
    )
    rows = log.listing()
    mapped = map_log(log, cmap).summary() if cmap else None
    if args.json:
        out: dict[str, Any] = {
            "file": log.path,
            "format": log.kind,
            "channels": rows,
            "meta": dict(log.meta),
            "complete": log.complete,
        }
        if not log.complete:
            out["reason"] = log.reason
        if mapped:
            out["map"] = mapped
        print_json(out)
        return 0
    usable = [r for r in rows if "unusable" not in r]
    status = "" if log.complete else f" (incomplete: {log.reason or 'no reason given'})"
    print(f"{log.path}: {log.kind}, {len(usable)} channels{status}")
    width = max([len("channel")] + [len(str(r["name"])) for r in rows])
    gw = max([len("group")] + [len(str(r["group"])) for r in rows])
    print(
        f"{'channel':<{width}}  {'group':<{gw}}  {'unit':<8}{'rate [Hz]':>10}{'samples':>9}"
        "  time [s]"
    )
    for r in usable:
        span = f"{_num(r['start_s'])} .. {_num(r['end_s'])}"
        flag = "  time not increasing" if r["time_problem"] else ""
        print(
            f"{r['name']:<{width}}  {r['group']:<{gw}}  {r['unit'] or '-':<8}"
            f"{_num(r['rate_hz'], '.4g'):>10}{r['samples']:>9}  {span}{flag}"
        )
    unordered = [r for r in usable if r["time_problem"]]
    if unordered:
        print("time base not strictly increasing (identify and validate refuse these channels):")
        for r in unordered:
            where = f"{r['name']}@{r['group']}" if r["group"] else r["name"]
            print(f"  {where}: {r['time_problem']}")
    bad = [r for r in rows if "unusable" in r]
    if bad:
        print("not channels:")
        for r in bad:
            where = f"{r['name']}@{r['group']}" if r["group"] else r["name"]
            print(f"  {where}: {r['unusable']}")
    if mapped:
        _print_map(mapped)
    return 0


def _print_map(mapped: dict[str, Any]) -> None:
    print("map:")
    for role, source in mapped["channels"].items():
        print(f"  {role:<10}{source}")
    print(f"grid: {mapped['grid']}")
    print(f"resampled: {', '.join(mapped['resampled']) or 'none'}")
    for k, (t0, t1, n) in enumerate(mapped["segments"], start=1):
        print(f"segment {k}: {t0:.6g} .. {t1:.6g} s, {n} samples")
    for a, b in mapped["gaps"]:
        print(f"gap: {a:.6g} .. {b:.6g} s (left out)")
    for note in mapped["notes"]:
        print(f"note: {note}")


def log_notes(measurements: list) -> list[dict[str, str]]:
    """For each measurement read from a field log: its channels, grid, resampling and
    segment (from its metadata), for the output of ``identify`` and ``validate``."""
    notes = []
    for m in measurements:
        if "grid" not in m.meta or "channels" not in m.meta:
            continue
        note = {
            "name": m.name,
            "channels": m.meta["channels"],
            "grid": m.meta["grid"],
            "resampled": m.meta.get("resampled", "none"),
        }
        if "segment" in m.meta:
            note["segment"] = m.meta["segment"]
        notes.append(note)
    return notes


def print_log_notes(notes: list[dict[str, str]]) -> None:
    """One line per field log read: ``read NAME: channels; grid ...; resampled: ...``."""
    for n in notes:
        extra = f"; segment {n['segment']}" if "segment" in n else ""
        print(
            f"read {n['name']}: {n['channels']}; grid {n['grid']}; resampled: "
            f"{n['resampled']}{extra}"
        )
