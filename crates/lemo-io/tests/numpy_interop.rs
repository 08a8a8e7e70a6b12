//! Interoperability with numpy (the set-up venv's): files written here are readable by numpy,
//! and numpy's files by us.
#![allow(clippy::unwrap_used)]

use lemo_io::{Array, Dim, Npz, NpzWriter};

/// Files written here must be readable by numpy, and numpy's files by us (checked against the
/// venv's numpy when `LEMO_PYTHON` is set, as `cargo xtask test` does).
#[test]
fn python_numpy_interop() {
    let py = lemo_testkit::python().expect("reference Python");
    let dir = tempfile::tempdir().expect("tempdir");
    let ours = dir.path().join("ours.npz");
    let theirs = dir.path().join("theirs.npz");
    let mut w = NpzWriter::new();
    w.add("f", Array::f32(&[2, 2], vec![1.0, 2.0, 3.0, 4.0]))
        .add("g", Array::string("male"))
        .add("b", Array::bool(&[2], vec![false, true]));
    w.write(&ours).unwrap();
    let script = r#"
import sys, numpy as np
z = np.load(sys.argv[1])
assert z['f'].dtype == np.float32 and z['f'].tolist() == [[1, 2], [3, 4]], z['f']
assert str(z['g']) == 'male' and z['b'].tolist() == [False, True]
np.savez(sys.argv[2], fo=np.asfortranarray(np.arange(6.0).reshape(2, 3)), u=np.array([1, 2], np.uint32),
         s=np.array(b'female'), o=np.array({'a': 1}, dtype=object), h=np.arange(4, dtype=np.int16))
np.savez_compressed(sys.argv[2][:-4] + '_deflate.npz', x=np.arange(1000.0))
"#;
    let st = std::process::Command::new(py)
        .arg("-c")
        .arg(script)
        .arg(&ours)
        .arg(&theirs)
        .status()
        .unwrap();
    assert!(st.success());
    let z = Npz::open(&theirs).unwrap();
    assert_eq!(
        z.f64("fo", &[Dim::Is(2), Dim::Is(3)]).unwrap().1,
        vec![0.0, 1.0, 2.0, 3.0, 4.0, 5.0]
    );
    assert_eq!(z.i64("u", &[Dim::Is(2)]).unwrap().1, vec![1, 2]);
    assert_eq!(z.i64("h", &[Dim::Is(4)]).unwrap().1, vec![0, 1, 2, 3]);
    assert_eq!(z.string("s").unwrap(), "female");
    assert_eq!(z.skipped, vec!["o".to_string()]);
    let c = Npz::open(dir.path().join("theirs_deflate.npz")).unwrap();
    assert_eq!(c.f64("x", &[Dim::Is(1000)]).unwrap().1[999], 999.0);
}
