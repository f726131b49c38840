"""``startrack demo``: the main job on built-in defaults, truth beside the answer.

Simulates a frame with the default camera (``startrack/data/default_camera.toml``) at a random attitude (hot
pixels and cosmic rays on), detects its stars, identifies them lost-in-space and prints the true attitude beside
the solution, with the errors and the times of each step.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

import startrack


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("demo", help="simulate a frame, detect and identify its stars, compare with the truth")
    p.add_argument("--seed", type=int, default=None, help="seed of the random pointing and noise (default: random)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from scipy.spatial.transform import Rotation

    from startrack.camera import default_camera
    from startrack.sensor import sensor_from_camera
    from startrack.simulate import simulate_frame
    from startrack.solution import format_probability
    from startrack.solve import solve_image

    if args.seed is not None and not 0 <= args.seed < 2**63:  # numpy's and the simulator's seeds
        from startrack.errors import UsageError

        raise UsageError(f"--seed must be an integer in 0..2^63-1, got {args.seed}")
    seed = int(args.seed) if args.seed is not None else int(np.random.SeedSequence().entropy % 2**31)
    rng = np.random.default_rng(seed)
    q_true = Rotation.random(random_state=rng).as_quat()
    desc = default_camera()
    print(f"startrack {startrack.__version__} demo (seed {seed})")
    t0 = time.perf_counter()
    frame = simulate_frame(desc, q_true, seed=seed)
    t1 = time.perf_counter()
    gain = sensor_from_camera(desc).gain_e_per_dn  # the simulated sensor: its gain is known
    sol = solve_image(frame.image, camera=desc.camera, gain_e_per_dn=gain)
    res = sol.result
    print(f"  frame     {desc.width_px} x {desc.height_px} px, FOV {desc.fov_x_deg:.2f} deg, "
          f"{len(frame.truth.hip)} stars imaged; simulated in {(t1 - t0) * 1e3:.0f} ms")
    print(f"  detected  {len(sol.xy_px)} stars in {sol.detect_time_s * 1e3:.1f} ms")
    if not res.solved:
        print(f"  solve     {res.status} after {res.candidates_tried} candidates ({res.solve_time_s * 1e3:.2f} ms)")
        return 1
    assert res.quaternion_xyzw is not None and res.sigma_cam_arcsec is not None
    err = Rotation.from_quat(res.quaternion_xyzw) * Rotation.from_quat(q_true).inv()
    e = np.degrees(err.as_rotvec()) * 3600
    print(f"  solved    {res.n_matches} stars identified in {res.solve_time_s * 1e3:.3f} ms "
          f"(false-match probability {format_probability(res.false_match_probability)})")
    print(f"              {'truth':>12} {'solution':>12}")
    print(f"  RA  [deg]   {frame.ra_deg:12.5f} {res.ra_deg:12.5f}")
    print(f"  Dec [deg]   {frame.dec_deg:12.5f} {res.dec_deg:12.5f}")
    print(f"  roll [deg]  {frame.roll_deg:12.5f} {res.roll_deg:12.5f}")
    s = res.sigma_cam_arcsec
    print(f"  error (camera x, y, roll): {e[0]:.2f}, {e[1]:.2f}, {e[2]:.2f} arcsec; "
          f"1-sigma {s[0]:.2f}, {s[1]:.2f}, {s[2]:.2f} arcsec")
    hit = set(map(int, frame.truth.hip))
    right = sum(int(h) in hit for h in res.match_hip)
    print(f"  identities: {right} of {res.n_matches} matched HIP numbers are stars of the frame")
    return 0 if math.degrees(float(np.linalg.norm(err.as_rotvec()))) < 0.1 else 1
