"""The largest difference between the numbers of two logs of the same run, topic by topic.

    python benchmarks/compare_logs.py A.mcap B.mcap

For checking that a faster version logs the numbers an older one logged: every topic but /timing
(the wall clock's), message by message and field by field; prints the largest absolute and
relative difference per topic and the message counts.
"""

import sys

import numpy as np

from cosim.runtime.mcapread import read_log


def numbers(message):
    """The message's numbers, flattened in key order (the keys as a tuple beside them); nested
    tables and lists (the review scene's entities) are walked, strings and booleans compared as
    keys (a text that differs is a field that differs)."""
    keys, values = [], []
    items = message.items() if isinstance(message, dict) else enumerate(message)
    for key, value in items:
        if isinstance(value, (dict, list)):
            sub_keys, sub_values = numbers(value)
            keys += [f"{key}.{k}" for k in sub_keys]
            values += sub_values
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            keys.append(key)
            values.append(float(value))
        else:
            keys.append(f"{key}={value!r}")
    return keys, values


def main():
    a, b = read_log(sys.argv[1]), read_log(sys.argv[2])
    topics = sorted((set(a.topics) | set(b.topics)) - {"/timing"})
    worst = 0.0
    for name in topics:
        ta, tb = a.topics.get(name), b.topics.get(name)
        if ta is None or tb is None or len(ta.messages) != len(tb.messages):
            print(f"{name}: messages {len(ta.messages) if ta else 0} vs {len(tb.messages) if tb else 0}")
            worst = float("inf")
            continue
        big = rel = 0.0
        for ma, mb in zip(ta.messages, tb.messages):
            (ka, va), (kb, vb) = numbers(ma), numbers(mb)
            if ka != kb:
                raise SystemExit(f"{name}: fields differ: {ka} vs {kb}")
            va, vb = np.array(va), np.array(vb)
            d = np.abs(va - vb)
            big = max(big, float(np.nanmax(d)) if d.size else 0.0)
            scale = np.maximum(np.abs(va), np.abs(vb))
            with np.errstate(invalid="ignore", divide="ignore"):
                r = np.where(scale > 0, d / scale, 0.0)
            rel = max(rel, float(np.nanmax(r)) if r.size else 0.0)
        worst = max(worst, big)
        print(f"{name:10s} {len(ta.messages):6d} messages  largest difference {big:.3g} "
              f"(relative {rel:.3g})")
    print(f"largest absolute difference over all topics: {worst:.3g}")


if __name__ == "__main__":
    main()
