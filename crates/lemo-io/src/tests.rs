use super::*;

fn roundtrip(w: &NpzWriter) -> Npz {
    let dir = tempfile::tempdir().expect("tempdir");
    let p = dir.path().join("a.npz");
    w.write(&p).expect("write");
    Npz::open(&p).expect("read")
}

#[test]
fn npz_roundtrip_all_dtypes() {
    let mut w = NpzWriter::new();
    w.add("f", Array::f32(&[2, 3], vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.5]))
        .add("d", Array::f64(&[3], vec![0.1, -2.0, 1e300]))
        .add("i", Array::i64(&[2], vec![-7, 9]))
        .add("b", Array::bool(&[3], vec![true, false, true]))
        .add("g", Array::string("female"))
        .add("s", Array::scalar(30.0));
    let z = roundtrip(&w);
    assert_eq!(z.get("f").unwrap().shape, vec![2, 3]);
    assert_eq!(z.f64("f", &[Dim::Is(2), Dim::Any]).unwrap().1[5], 6.5);
    assert_eq!(z.i64("i", &[Dim::Any]).unwrap().1, vec![-7, 9]);
    assert_eq!(z.get("b").unwrap().data, Data::Bool(vec![true, false, true]));
    assert_eq!(z.string("g").unwrap(), "female");
    assert_eq!(z.scalar("s").unwrap(), 30.0);
}

#[test]
fn errors_name_file_key_and_shapes() {
    let mut w = NpzWriter::new();
    w.add("x", Array::f64(&[2, 2], vec![1.0, f64::NAN, 0.0, 0.0]));
    let z = roundtrip(&w);
    let e = z.get("missing").unwrap_err().to_string();
    assert!(e.contains("missing key `missing`") && e.contains("keys found: x") && e.contains("a.npz"), "{e}");
    let e = z.f64("x", &[Dim::Any, Dim::Is(3)]).unwrap_err().to_string();
    assert!(e.contains("`x` has shape [2, 2], expected [N, 3]"), "{e}");
    let e = z.f64("x", &[Dim::Any, Dim::Is(2)]).unwrap_err().to_string();
    assert!(e.contains("non-finite value (NaN) at flat index 1"), "{e}");
    let e = z.string("x").unwrap_err().to_string();
    assert!(e.contains("expected a string scalar"), "{e}");
}

#[test]
fn not_an_npz_is_a_format_error() {
    let dir = tempfile::tempdir().expect("tempdir");
    let p = dir.path().join("bad.npz");
    std::fs::write(&p, b"hello").unwrap();
    let e = Npz::open(&p).unwrap_err();
    assert!(matches!(e, IoError::Format { .. }), "{e}");
    let e = Npz::open(dir.path().join("none.npz")).unwrap_err().to_string();
    assert!(e.contains("none.npz"), "{e}");
}

#[test]
fn fortran_order_is_transposed_to_c() {
    assert_eq!(fortran_to_c(&[2, 3]), vec![0, 2, 4, 1, 3, 5]);
}

#[test]
fn atomic_write_keeps_old_file_on_error() {
    let dir = tempfile::tempdir().expect("tempdir");
    let p = dir.path().join("keep.txt");
    std::fs::write(&p, b"old").unwrap();
    let r = write_atomic(&p, |_| Err(std::io::Error::other("boom")));
    assert!(r.is_err());
    assert_eq!(std::fs::read(&p).unwrap(), b"old");
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1, "temporary file left behind");
}

/// Files written here must be readable by numpy, and numpy's files by us (checked against the
/// venv's numpy when `LEMO_PYTHON` is set, as `cargo xtask test` does).
#[test]
fn numpy_interop() {
    let py = reference::python().expect("reference Python");
    let dir = tempfile::tempdir().expect("tempdir");
    let ours = dir.path().join("ours.npz");
    let theirs = dir.path().join("theirs.npz");
    let mut w = NpzWriter::new();
    w.add("f", Array::f32(&[2, 2], vec![1.0, 2.0, 3.0, 4.0])).add("g", Array::string("male")).add("b", Array::bool(&[2], vec![false, true]));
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
    let st = std::process::Command::new(py).arg("-c").arg(script).arg(&ours).arg(&theirs).status().unwrap();
    assert!(st.success());
    let z = Npz::open(&theirs).unwrap();
    assert_eq!(z.f64("fo", &[Dim::Is(2), Dim::Is(3)]).unwrap().1, vec![0.0, 1.0, 2.0, 3.0, 4.0, 5.0]);
    assert_eq!(z.i64("u", &[Dim::Is(2)]).unwrap().1, vec![1, 2]);
    assert_eq!(z.i64("h", &[Dim::Is(4)]).unwrap().1, vec![0, 1, 2, 3]);
    assert_eq!(z.string("s").unwrap(), "female");
    assert_eq!(z.skipped, vec!["o".to_string()]);
    let c = Npz::open(dir.path().join("theirs_deflate.npz")).unwrap();
    assert_eq!(c.f64("x", &[Dim::Is(1000)]).unwrap().1[999], 999.0);
}

#[test]
fn npz_bytes_are_reproducible() {
    let mut w = NpzWriter::new();
    w.add("x", Array::f32(&[2], vec![1.0, 2.0]));
    let a = w.to_bytes().unwrap();
    std::thread::sleep(std::time::Duration::from_millis(2100)); // zip timestamps have 2 s resolution
    assert_eq!(a, w.to_bytes().unwrap());
}
