#!/usr/bin/python3
"""Where a refiner stage's time goes, from a `perf script` of a `toch bench` run.

Each sample whose call stack passes through a stage's entry function (the network step:
`StreamingDenoiser::Step`; the fit: `Fitter::Fit`; the field: `FieldComputer::Compute`) is
counted for that stage, by the library and the function it was in (the leaf), and by the first
frame outside Eigen (who asked for the matrix products). Shares are of the stage's samples.

    perf record -F 400 --call-graph dwarf,32768 -o perf.data -- \\
        taskset -c 1 build/apps/toch bench --points 2000 --faces 100000 --sequences 2
    perf script -i perf.data -F comm,tid,ip,sym,dso --no-inline > perf.txt
    bench/perf_stage_shares.py perf.txt

The stacks need DWARF unwinding (`--call-graph dwarf`): the release build keeps no frame pointers.
"""

import argparse
import collections
import re

STAGES = {
    "network": "StreamingDenoiser::Step",
    "fit": "Fitter::Fit",
    "field": "FieldComputer::Compute",
}
FRAME = re.compile(r"\s*[0-9a-f]+ (.*) \((.*)\)$")


def samples(path):
    """Each sample's frames, leaf first, as (function, library file name)."""
    with open(path) as stream:
        for block in stream.read().split("\n\n"):
            frames = []
            for line in block.strip().split("\n")[1:]:
                match = FRAME.match(line)
                if match:
                    frames.append((match.group(1), match.group(2).rsplit("/", 1)[-1]))
            if frames:
                yield frames


def short(function):
    """The function's name without its template and call arguments."""
    function = function.replace("(anonymous namespace)", "{anonymous}")
    return re.sub(r"\(.*", "", re.sub(r"<.*>", "<>", function))[:100]


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("script", help="the output of `perf script -F comm,tid,ip,sym,dso`")
    parser.add_argument("--top", type=int, default=8, help="rows per table")
    args = parser.parse_args()
    counts = {stage: collections.Counter() for stage in STAGES}
    tables = {stage: {k: collections.Counter() for k in ("library", "function", "caller")}
              for stage in STAGES}
    total = 0
    for frames in samples(args.script):
        total += 1
        for stage, entry in STAGES.items():
            if not any(entry in function for function, _ in frames):
                continue
            counts[stage]["samples"] += 1
            tables[stage]["library"][frames[0][1]] += 1
            tables[stage]["function"][short(frames[0][0])] += 1
            caller = next((f for f, _ in frames if "Eigen::" not in f and f != "[unknown]"), "?")
            tables[stage]["caller"][short(caller)] += 1
    print("%d samples in all" % total)
    for stage in STAGES:
        n = counts[stage]["samples"]
        print("\n%s: %d samples (%.1f%% of all)" % (stage, n, 100.0 * n / max(total, 1)))
        for kind, table in tables[stage].items():
            print("  by %s:" % kind)
            for name, count in table.most_common(args.top):
                print("    %5.1f%%  %s" % (100.0 * count / n, name))


if __name__ == "__main__":
    main()
