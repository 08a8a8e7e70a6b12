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

/// `.npy` bytes (version 1) with header text `dict` and `data`.
fn npy_bytes(dict: &str, data: &[u8]) -> Vec<u8> {
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend((dict.len() as u16).to_le_bytes());
    out.extend(dict.as_bytes());
    out.extend(data);
    out
}

/// An `.npz` archive of raw entries (name, bytes).
fn npz_bytes(entries: &[(&str, Vec<u8>)]) -> Vec<u8> {
    let mut cursor = io::Cursor::new(Vec::new());
    {
        let mut zip = zip::ZipWriter::new(&mut cursor);
        for (name, bytes) in entries {
            zip.start_file(*name, zip::write::FileOptions::default())
                .unwrap();
            zip.write_all(bytes).unwrap();
        }
        zip.finish().unwrap();
    }
    cursor.into_inner()
}

fn open_npy(bytes: &[u8]) -> Result<Array> {
    let dir = tempfile::tempdir().expect("tempdir");
    let p = dir.path().join("x.npy");
    std::fs::write(&p, bytes).unwrap();
    read_npy(&p)
}

fn open_npz(bytes: Vec<u8>) -> Result<Npz> {
    Npz::from_reader(io::Cursor::new(bytes), Path::new("x.npz"))
}

#[test]
fn shape_arithmetic_is_checked() {
    for shape in [
        "(4294967296, 4294967296)",
        "(4611686018427387904, 4)",
        "(9223372036854775808,)",
        "(18446744073709551615, 0)",
        "(0, 9223372036854775807, 2)",
        "(99999999999999999999,)",
    ] {
        let dict = format!("{{'descr': '<f8', 'fortran_order': False, 'shape': {shape}, }}");
        let e = open_npy(&npy_bytes(&dict, &[0u8; 64]))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("x.npy") && (e.contains("shape") || e.contains("out of range")),
            "{shape}: {e}"
        );
        let e = open_npz(npz_bytes(&[("a.npy", npy_bytes(&dict, &[0u8; 64]))]))
            .unwrap_err()
            .to_string();
        assert!(e.contains("x.npz") && e.contains("`a`"), "{shape}: {e}");
    }
}

#[test]
fn sizes_are_checked_before_allocating() {
    // a trillion elements declared, 64 bytes present: refused from the header
    let dict = "{'descr': '<f8', 'fortran_order': False, 'shape': (1000000000000,), }";
    let e = open_npy(&npy_bytes(dict, &[0u8; 64]))
        .unwrap_err()
        .to_string();
    assert!(e.contains("needs 8000000000000 data bytes"), "{e}");
    let e = open_npz(npz_bytes(&[("a.npy", npy_bytes(dict, &[0u8; 64]))]))
        .unwrap_err()
        .to_string();
    assert!(e.contains("needs 8000000000000 data bytes"), "{e}");
    // a header length of 4 GiB (version 2)
    let mut b = b"\x93NUMPY\x02\x00".to_vec();
    b.extend(u32::MAX.to_le_bytes());
    let e = open_npy(&b).unwrap_err().to_string();
    assert!(e.contains("header length 4294967295"), "{e}");
    // zero-size elements would make any element count free
    let dict = "{'descr': '<U0', 'fortran_order': False, 'shape': (1000000000000,), }";
    let e = open_npy(&npy_bytes(dict, &[])).unwrap_err().to_string();
    assert!(e.contains("<U0"), "{e}");
    // a header nested beyond any numpy header
    let deep = format!(
        "{{'descr': '<f8', 'fortran_order': False, 'shape': {}1{}, }}",
        "(".repeat(5000),
        ")".repeat(5000)
    );
    let e = open_npy(&npy_bytes(&deep, &[])).unwrap_err().to_string();
    assert!(e.contains("nested deeper"), "{e}");
    // truncated data
    let dict = "{'descr': '<f8', 'fortran_order': False, 'shape': (3,), }";
    let e = open_npy(&npy_bytes(dict, &[0u8; 20]))
        .unwrap_err()
        .to_string();
    assert!(e.contains("needs 24 data bytes, the file holds 20"), "{e}");
}

#[test]
fn headers_and_dtypes_numpy_writes_are_read() {
    let f = |v: f64| v.to_le_bytes();
    let data: Vec<u8> = [1.5, -2.0].iter().flat_map(|&v| f(v)).collect();
    let a = open_npy(&npy_bytes(
        "{'descr': '<f8', 'fortran_order': False, 'shape': (2L,), }   \n",
        &data,
    ))
    .unwrap();
    assert_eq!(a.data, Data::F64(vec![1.5, -2.0]));
    let be: Vec<u8> = [7i32, -1].iter().flat_map(|v| v.to_be_bytes()).collect();
    let a = open_npy(&npy_bytes(
        "{\"descr\": \">i4\", \"fortran_order\": False, \"shape\": (1, 2)}",
        &be,
    ))
    .unwrap();
    assert_eq!(
        (a.shape.clone(), a.data),
        (vec![1, 2], Data::I64(vec![7, -1]))
    );
    let e = open_npy(&npy_bytes(
        "{'descr': '<f8', 'fortran_order': False, 'shape': (1,), 'shape': (2,)}",
        &data,
    ))
    .unwrap_err()
    .to_string();
    assert!(e.contains("appears twice"), "{e}");
    let e = open_npy(&npy_bytes(
        "{'descr': [('x', '<f4')], 'fortran_order': False, 'shape': (1,)}",
        &data,
    ))
    .unwrap_err();
    assert!(matches!(e, IoError::DType { .. }), "{e}");
}

#[test]
fn object_arrays_are_errors_not_absent_keys() {
    let obj = npy_bytes(
        "{'descr': '|O', 'fortran_order': False, 'shape': (), }",
        b"\x80\x02N.",
    );
    let z = open_npz(npz_bytes(&[("body_pose.npy", obj)])).unwrap();
    assert!(z.contains("body_pose"));
    let e = z.get("body_pose").unwrap_err().to_string();
    assert!(
        e.contains("`body_pose`") && e.contains("object (pickled)"),
        "{e}"
    );
    let e = z
        .f64("body_pose", &[Dim::Any, Dim::Any])
        .unwrap_err()
        .to_string();
    assert!(e.contains("object (pickled)"), "{e}");
}

#[test]
fn duplicate_entries_are_refused() {
    let dict = "{'descr': '<f8', 'fortran_order': False, 'shape': (), }";
    let one = npy_bytes(dict, &1.0f64.to_le_bytes());
    let e = open_npz(npz_bytes(&[("a.npy", one.clone()), ("a.npy", one)]))
        .unwrap_err()
        .to_string();
    assert!(e.contains("entry `a` appears twice"), "{e}");
}

#[test]
fn streamed_npz_reads_back() {
    let dir = tempfile::tempdir().expect("tempdir");
    let p = dir.path().join("s.npz");
    let arrays = vec![
        ("v".to_string(), vec![3, 2]),
        ("j".to_string(), vec![4]),
        ("e".to_string(), vec![0, 5]),
    ];
    write_npz_f32_streamed(&p, &arrays, &mut |i, push| match i {
        0 => {
            push(&[0.0, 1.0, 2.0])?;
            push(&[3.0, 4.0, 5.0])
        }
        1 => push(&[9.0; 4]),
        _ => Ok(()),
    })
    .unwrap();
    let z = Npz::open(&p).unwrap();
    assert_eq!(z.f64("v", &[Dim::Is(3), Dim::Is(2)]).unwrap().1[5], 5.0);
    assert_eq!(z.f64("j", &[Dim::Is(4)]).unwrap().1, vec![9.0; 4]);
    assert_eq!(z.get("e").unwrap().shape, vec![0, 5]);
    // a short array is an error and leaves nothing behind
    let q = dir.path().join("short.npz");
    let e = write_npz_f32_streamed(&q, &arrays, &mut |_, push| push(&[1.0])).unwrap_err();
    assert!(e.to_string().contains("1 of 6 values"), "{e}");
    assert!(!q.exists());
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
}

#[test]
fn stale_temp_files_of_dead_writers_are_removed() {
    let dir = tempfile::tempdir().expect("tempdir");
    let sub = dir.path().join("stage1");
    std::fs::create_dir_all(&sub).unwrap();
    // pid 0 never names a user process; our own pid is alive
    let dead = sub.join(".motion.npz.tmp-0");
    let ours = dir
        .path()
        .join(format!(".fit.npz.tmp-{}", std::process::id()));
    let plain = sub.join("motion.npz");
    for p in [&dead, &ours, &plain] {
        std::fs::write(p, b"x").unwrap();
    }
    let removed = remove_stale_temp_files(dir.path(), 2).unwrap();
    if Path::new("/proc/self").exists() {
        assert_eq!(removed, vec![dead.clone()]);
        assert!(!dead.exists());
    }
    assert!(ours.exists() && plain.exists());
}

/// A stored entry whose data no longer matches the archive's CRC-32 (one flipped bit) is an error
/// naming the file and the entry: it used to be read as silently different values.
#[test]
fn damaged_entries_fail_their_checksum() {
    let dict = "{'descr': '<f8', 'fortran_order': False, 'shape': (4,), }";
    let data: Vec<u8> = [1.0f64, 2.0, 3.0, 4.0]
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    let npy = npy_bytes(dict, &data);
    let mut cursor = io::Cursor::new(Vec::new());
    {
        let mut zip = zip::ZipWriter::new(&mut cursor);
        let opts =
            zip::write::FileOptions::default().compression_method(zip::CompressionMethod::Stored);
        zip.start_file("a.npy", opts).unwrap();
        zip.write_all(&npy).unwrap();
        zip.finish().unwrap();
    }
    let mut bytes = cursor.into_inner();
    assert!(open_npz(bytes.clone()).is_ok());
    // the last byte of the array's data inside the stored entry
    let at = bytes
        .windows(8)
        .position(|w| w == 4.0f64.to_le_bytes())
        .unwrap()
        + 7;
    bytes[at] ^= 0x01;
    let e = open_npz(bytes).unwrap_err().to_string();
    assert!(
        e.contains("x.npz") && e.contains("`a`") && e.contains("checksum"),
        "{e}"
    );
}
