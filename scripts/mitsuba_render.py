#!/usr/bin/env python3
"""Renders a Mitsuba 3 scene (written by `hemi export-mitsuba`) for hemi's
benchmark and correctness tests, timing load, JIT compilation, rendering and
readback separately.

One shot:
    mitsuba_render.py SCENE.xml --spp N --seed S --out IMG.exr [--json T.json]
Serve (used by `hemi bench --peer mitsuba`): loads the scene once, prints one
JSON line {"ready": true, ...}, then answers each JSON request line
{"spp": N, "seed": S, "out": "IMG.exr"} with one JSON line of timings.

Run with .venv-mitsuba/bin/python (scripts/setup-mitsuba.sh). Unless already
set, DRJIT_LIBLLVM_PATH and DRJIT_CACHE_DIR are taken from the venv's env.sh.

Timings (seconds): `wall` is mi.render plus evaluation of the image;
`jit` is Dr.Jit's code generation + LLVM compile time for the kernels launched
(from dr.kernel_history()); `render` = wall − jit; `readback` copies the image
to host memory (numpy). A request renders in passes of at most --max-pass-spp
samples per pixel (independent seeds, averaged: exact with a box filter) so a
high sample count does not need one wavefront of width × height × spp lanes.
"""
import argparse
import json
import os
import sys
import time


def load_env():
    env = os.path.join(sys.prefix, "env.sh")
    if not os.path.exists(env):
        return
    for line in open(env):
        line = line.strip()
        if line.startswith("export ") and "=" in line:
            k, v = line[len("export "):].split("=", 1)
            os.environ.setdefault(k, v)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("scene")
    ap.add_argument("--variant", default="llvm_ad_rgb")
    ap.add_argument("--threads", type=int, default=0, help="Dr.Jit worker threads (0: all cores)")
    ap.add_argument("--spp", type=int)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out")
    ap.add_argument("--json")
    ap.add_argument("--serve", action="store_true")
    ap.add_argument("--max-pass-spp", type=int, default=64)
    ap.add_argument("--width", type=int)
    ap.add_argument("--height", type=int)
    ap.add_argument("--max-depth", type=int)
    a = ap.parse_args()
    if not a.serve and (a.spp is None or a.out is None):
        ap.error("--spp and --out are needed unless --serve")

    load_env()
    # The JSON replies get the real stdout to themselves: Mitsuba's logger
    # (warnings such as a sampler rounding its sample count) writes to file
    # descriptor 1, which from here on goes to stderr.
    sys.stdout.flush()
    reply_out = os.fdopen(os.dup(1), "w")
    os.dup2(2, 1)
    sys.stdout = reply_out
    t0 = time.perf_counter()
    import drjit as dr
    import mitsuba as mi
    import numpy as np

    mi.set_variant(a.variant)
    if a.threads > 0:
        dr.set_thread_count(a.threads)
    t_import = time.perf_counter() - t0
    params = {}
    if a.width:
        params["resx"] = a.width
    if a.height:
        params["resy"] = a.height
    if a.max_depth:
        params["max_depth"] = a.max_depth
    t0 = time.perf_counter()
    scene = mi.load_file(a.scene, **params)
    load_s = time.perf_counter() - t0
    jit_mode = a.variant.startswith(("llvm", "cuda"))
    if jit_mode:
        dr.set_flag(dr.JitFlag.KernelHistory, True)
        dr.kernel_history()  # drop what loading launched

    def render(spp, seed, out):
        passes = []
        left = spp
        while left > 0:
            n = min(left, a.max_pass_spp)
            passes.append(n)
            left -= n
        acc = None
        t0 = time.perf_counter()
        for k, n in enumerate(passes):
            # Distinct seeds for every (request seed, pass).
            img = mi.render(scene, spp=n, seed=seed * 65536 + k)
            img = img * (n / spp)
            acc = img if acc is None else acc + img
            dr.eval(acc)
        dr.sync_thread()
        wall = time.perf_counter() - t0
        t0 = time.perf_counter()
        arr = np.array(acc, dtype=np.float32)
        readback = time.perf_counter() - t0
        jit = 0.0
        kernels = cache_hits = 0
        if jit_mode:
            for k in dr.kernel_history():
                kernels += 1
                cache_hits += bool(k.get("cache_hit", False))
                jit += (k.get("codegen_time", 0.0) + k.get("backend_time", 0.0)) / 1000.0
        t0 = time.perf_counter()
        mi.Bitmap(arr[:, :, :3]).write(out)
        write = time.perf_counter() - t0
        return {
            "spp": spp,
            "seed": seed,
            "passes": len(passes),
            "wall": wall,
            "jit": jit,
            "render": max(wall - jit, 0.0),
            "readback": readback,
            "write": write,
            "kernels": kernels,
            "cache_hits": cache_hits,
            "out": out,
        }

    info = {
        "ready": True,
        "variant": a.variant,
        "mitsuba": mi.__version__,
        "drjit": dr.__version__,
        "threads": dr.thread_count() if jit_mode else os.cpu_count(),
        "import": t_import,
        "load": load_s,
    }
    if not a.serve:
        r = render(a.spp, a.seed, a.out)
        r.update(info)
        del r["ready"]
        text = json.dumps(r)
        if a.json:
            with open(a.json, "w") as f:
                f.write(text + "\n")
        print(text)
        return
    print(json.dumps(info), flush=True)
    for line in sys.stdin:
        line = line.strip()
        if not line:
            continue
        try:
            req = json.loads(line)
            reply = render(int(req["spp"]), int(req["seed"]), req["out"])
        except Exception as e:  # report, keep serving
            reply = {"error": f"{type(e).__name__}: {e}"}
        print(json.dumps(reply), flush=True)


if __name__ == "__main__":
    main()
