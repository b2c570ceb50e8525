"""Make the example traces bundled for `jslew closeloop --example`.

The virtual lab (`jslew.lab_traces`) measures the paper's 30 deg output-feedback slew
in air and in vacuum, 20 s at 100 Hz, channels e_p, e_o1, e_o2, e_a (the paper's), on
a truth the trace files do not name: the canonical panel with 5 modes, full drag and
a compliant gear mesh (`gear_compliance`), recorded with 0.5 % white noise. The mesh
compliance softens the closed loop's first mode by about 10 % (the paper blames the
gear train's backlash for a 13 % softening); `truth.json` holds the truth, for scoring
only.

Run from the repository root:

    python examples/make_example_traces.py            # writes jslew/examples/
    python examples/make_example_traces.py --out DIR  # elsewhere
"""

from __future__ import annotations

import argparse
from pathlib import Path

import jslew

# The truth: a mesh compliance that lowers the first closed-loop mode by ~10 %
# (0.378 -> 0.34 Hz), with a light mesh damper; everything else canonical.
COMPLIANCE = 7e-4  # 1/k_g, rad/(N m), output side
MESH_DAMPING = 2.0  # c_g, N m s/rad, output side
# Gear-train drag the fit must find: C_v N_g^2 = 18 N m s/rad, ~9 % of the back-EMF's.
C_V = 2e-5  # N m s/rad, motor side
N_MODES = 5
NOISE = jslew.LabNoise(relative=0.005)
SEED = 20240605
EXPERIMENTS = tuple(
    jslew.LabExperiment(
        atmosphere=atmosphere,
        controller="output_feedback",
        slew_deg=30.0,
        duration=20.0,
        rate=100.0,
        channels=("e_p", "e_o1", "e_o2", "e_a"),
    )
    for atmosphere in ("air", "vacuum")
)


def truth() -> jslew.LabTruth:
    effect = jslew.make_effect("gear_compliance", **{"1/k_g": COMPLIANCE, "c_g": MESH_DAMPING})
    return jslew.LabTruth(effects=(effect,), parameters={"C_v": C_V}, n_modes=N_MODES, drag="full")


def main(argv=None) -> None:
    here = Path(__file__).resolve().parent
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--out",
        type=Path,
        default=here.parent / "jslew" / "examples",
        help="directory to write air.csv, vacuum.csv and truth.json to",
    )
    args = parser.parse_args(argv)
    run = jslew.lab_traces(EXPERIMENTS, truth(), noise=NOISE, seed=SEED)
    paths = jslew.write_lab(args.out, run, precision=8)
    for name, path in paths.items():
        print(f"{name}: {path} ({path.stat().st_size / 1e3:.0f} kB)")


if __name__ == "__main__":
    main()
