"""Writes small AMASS files of both flavours (and broken ones) with numpy, for the Rust reader tests.

usage: amass_files.py OUT_DIR
Each file's expected content is recomputable from the seed; the Rust test checks the values it
reads against the arrays written here (saved again in expected.npz, flat).
"""
import sys
import numpy as np

out = sys.argv[1]
rng = np.random.default_rng(7)
n = 9
poses_h = rng.normal(size=(n, 156))
trans = rng.normal(size=(n, 3))
betas = rng.normal(size=(16,))
np.savez(f"{out}/smplh.npz", poses=poses_h, trans=trans, betas=betas, gender=np.array("female"),
         mocap_framerate=np.array(120.0), dmpls=np.zeros((n, 8)))
# byte-string gender, as old AMASS files have it
np.savez(f"{out}/smplh_bytes.npz", poses=poses_h, trans=trans, betas=betas, gender=np.array(b"male"),
         mocap_framerate=np.array(60.0))

root = rng.normal(size=(n, 3)); body = rng.normal(size=(n, 63)); hand = rng.normal(size=(n, 90))
jaw = rng.normal(size=(n, 3)); eye = rng.normal(size=(n, 6))
poses_x = np.concatenate([root, body, jaw, eye, hand], axis=1)
np.savez(f"{out}/smplx.npz", poses=poses_x, root_orient=root, pose_body=body, pose_hand=hand, pose_jaw=jaw,
         pose_eye=eye, trans=trans, betas=betas, gender=np.array("neutral"), mocap_frame_rate=np.array(30.0),
         surface_model_type=np.array("smplx"), num_betas=np.array(16))

# broken files
np.savez(f"{out}/neither.npz", foo=np.zeros(3), trans=trans)
np.savez(f"{out}/fps0.npz", poses=poses_h, trans=trans, betas=betas, gender=np.array("male"), mocap_framerate=np.array(0.0))
bad = poses_h.copy(); bad[4, 70] = np.nan
np.savez(f"{out}/nan.npz", poses=bad, trans=trans, betas=betas, gender=np.array("male"), mocap_framerate=np.array(120.0))
np.savez(f"{out}/fpsnan.npz", poses=poses_h, trans=trans, betas=betas, gender=np.array("male"), mocap_framerate=np.array(np.nan))
np.savez(f"{out}/missing.npz", root_orient=root, pose_body=body, trans=trans, betas=betas, gender=np.array("male"),
         mocap_frame_rate=np.array(30.0))
np.savez(f"{out}/shape.npz", poses=poses_h[:, :150], trans=trans, betas=betas, gender=np.array("male"), mocap_framerate=np.array(120.0))
np.savez(f"{out}/gender.npz", poses=poses_h, trans=trans, betas=betas, gender=np.array("robot"), mocap_framerate=np.array(120.0))

np.savez(f"{out}/expected.npz", poses_h=poses_h, trans=trans, betas=betas, root=root, body=body, hand=hand, jaw=jaw, eye=eye)


def check_written(path):
    """Reads back a file written by the Rust writer and prints a check line."""
    d = np.load(path)
    assert str(d["surface_model_type"]) == "smplx"
    p = d["poses"]
    assert np.array_equal(p[:, :3], d["root_orient"]) and np.array_equal(p[:, 3:66], d["pose_body"])
    assert np.array_equal(p[:, 66:69], d["pose_jaw"]) and np.array_equal(p[:, 69:75], d["pose_eye"])
    assert np.array_equal(p[:, 75:165], d["pose_hand"])
    print("written-ok", str(d["gender"]), float(d["mocap_frame_rate"]), p.shape[0])


if len(sys.argv) > 2:
    check_written(sys.argv[2])
