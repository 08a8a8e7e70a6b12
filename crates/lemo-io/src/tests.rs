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
    assert_eq!(
        z.get("b").unwrap().data,
        Data::Bool(vec![true, false, true])
    );
    assert_eq!(z.string("g").unwrap(), "female");
    assert_eq!(z.scalar("s").unwrap(), 30.0);
}

#[test]
fn errors_name_file_key_and_shapes() {
    let mut w = NpzWriter::new();
    w.add("x", Array::f64(&[2, 2], vec![1.0, f64::NAN, 0.0, 0.0]));
    let z = roundtrip(&w);
    let e = z.get("missing").unwrap_err().to_string();
    assert!(
        e.contains("missing key `missing`") && e.contains("keys found: x") && e.contains("a.npz"),
        "{e}"
    );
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
    let e = Npz::open(dir.path().join("none.npz"))
        .unwrap_err()
        .to_string();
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
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        1,
        "temporary file left behind"
    );
}

#[test]
fn npz_bytes_are_reproducible() {
    let mut w = NpzWriter::new();
    w.add("x", Array::f32(&[2], vec![1.0, 2.0]));
    let a = w.to_bytes().unwrap();
    std::thread::sleep(std::time::Duration::from_millis(2100)); // zip timestamps have 2 s resolution
    assert_eq!(a, w.to_bytes().unwrap());
}
