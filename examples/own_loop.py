"""Your own JSBSim loop with flexsim's flexible aircraft: conf3 through moderate turbulence, rigid
and flexible, with a wing-root-style figure of merit computed as you go.

    .venv/bin/python examples/own_loop.py [--seconds 60] [--out runs/examples]

The rigid run is JSBSim's rigid aircraft (Flexible at the rigid level sets zero loads); the
flexible one adds the incremental loads and the modes. Each frame the loop reads what it wants
(here eta1 and the incremental pitching moment) from `flex`; the CSV recorder is optional
(`record=`).
"""

import argparse
import math
import os

import jsbsim

import flexbridge

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), ".."))  # the JSBSim root of this repository


def fly(level: str, seconds: float, csv: str) -> dict:
    """conf3's turbulence script for `seconds` at `level`: the RMS about the trimmed state of eta1
    (the first wing bending mode), of the incremental pitching moment and of the load factor."""
    fdm = jsbsim.FGFDMExec(ROOT)
    fdm.set_debug_level(0)
    fdm.load_script(os.path.join(ROOT, "scripts", "conf3_turbulence.xml"))
    fdm.run_ic()
    squares = {"eta1": 0.0, "dM_N_m": 0.0, "nz_g": 0.0}
    frames = 0
    with flexbridge.Flexible(fdm, conf="conf3", level=level, record=csv) as flex:
        flex.trim()  # the coupled trim at the script's condition
        trim = None
        while flex.run() and fdm.get_sim_time() < seconds:
            now = {"eta1": flex.eta[0] if flex.eta else 0.0, "dM_N_m": flex.loads.dM,
                   "nz_g": fdm["accelerations/Nz"]}
            trim = trim or now  # the first frame is the trimmed state
            for k in squares:
                squares[k] += (now[k] - trim[k]) ** 2
            frames += 1
    rms = {k: math.sqrt(v / frames) for k, v in squares.items()}
    rms["frames"] = frames
    return rms


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seconds", type=float, default=60.0, help="simulated time to fly (the script has 60 s)")
    p.add_argument("--out", default=os.path.join("runs", "examples"), help="folder for the CSVs")
    a = p.parse_args()
    os.makedirs(a.out, exist_ok=True)
    rigid = fly("rigid", a.seconds, os.path.join(a.out, "own_loop-rigid.csv"))
    flexible = fly("dynamic", a.seconds, os.path.join(a.out, "own_loop.csv"))
    print(f"conf3 in turbulence, {flexible['frames']} frames ({a.seconds:g} s), RMS about the trim:")
    print(f"  eta1 RMS            {flexible['eta1']:.4f}")
    print(f"  incremental dM RMS  {flexible['dM_N_m']:.0f} N m")
    print(f"  nz RMS              rigid {rigid['nz_g']:.4f} g, flexible {flexible['nz_g']:.4f} g")
    print(f"  CSVs in {a.out}")

if __name__ == "__main__":
    main()
