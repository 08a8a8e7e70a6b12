//! Weight files: `.safetensors` (this project's format, written atomically) and `.npz` (LEMO's
//! tensors as shipped beside the legacy pickles, key = state-dict name). Loading into a network checks
//! the whole file first and reports every missing, mis-shaped and unexpected tensor at once.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use tch::nn::VarStore;
use tch::{Device, Kind, Tensor};

use crate::{PriorError, Result};

/// Tensors read from one or more weight files, by name, plus the safetensors metadata (string map).
#[derive(Debug, Default)]
pub struct NamedTensors {
    pub paths: Vec<PathBuf>,
    pub tensors: BTreeMap<String, Tensor>,
    pub metadata: BTreeMap<String, String>,
}

fn ckpt_err(path: &Path, message: impl Into<String>) -> PriorError {
    PriorError::Checkpoint {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

impl NamedTensors {
    /// Reads `path` (`.safetensors` or `.npz`, by extension). Floating-point arrays become f32
    /// tensors (f64 is kept as f64 for `.safetensors`), integer arrays i64.
    pub fn read(path: &Path) -> Result<NamedTensors> {
        let mut out = NamedTensors::default();
        out.add_file(path)?;
        Ok(out)
    }

    /// Reads several files into one map (e.g. LEMO's `Enc_last_model` + `Dec_last_model`); a name
    /// present in two files is an error.
    pub fn read_all(paths: &[PathBuf]) -> Result<NamedTensors> {
        let mut out = NamedTensors::default();
        for p in paths {
            out.add_file(p)?;
        }
        Ok(out)
    }

    fn insert(&mut self, path: &Path, name: String, t: Tensor) -> Result<()> {
        if t.is_floating_point() {
            let bad = t.numel()
                - usize::try_from(t.isfinite().sum(Kind::Int64).int64_value(&[])).unwrap_or(0);
            if bad > 0 {
                return Err(ckpt_err(
                    path,
                    format!("tensor `{name}` holds {bad} non-finite value(s) (NaN or infinity)"),
                ));
            }
        }
        if self.tensors.contains_key(&name) {
            return Err(ckpt_err(
                path,
                format!(
                    "tensor `{name}` is also in an earlier file ({:?})",
                    self.paths
                ),
            ));
        }
        self.tensors.insert(name, t);
        Ok(())
    }

    fn add_file(&mut self, path: &Path) -> Result<()> {
        let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
        match ext {
            "npz" => {
                let npz = lemo_io::Npz::open(path)?;
                for (name, arr) in &npz.arrays {
                    let shape: Vec<i64> = arr.shape.iter().map(|&s| s as i64).collect();
                    let t = match &arr.data {
                        lemo_io::Data::F32(v) => Tensor::from_slice(v).reshape(&shape[..]),
                        lemo_io::Data::F64(v) => Tensor::from_slice(v)
                            .to_kind(Kind::Float)
                            .reshape(&shape[..]),
                        lemo_io::Data::I64(v) => Tensor::from_slice(v).reshape(&shape[..]),
                        _ => {
                            return Err(ckpt_err(
                                path,
                                format!(
                                    "array `{name}` has dtype {}, expected a float or int64 array",
                                    arr.dtype_name()
                                ),
                            ));
                        }
                    };
                    self.insert(path, name.clone(), t)?;
                }
            }
            "safetensors" => {
                let bytes = std::fs::read(path).map_err(|source| lemo_io::IoError::Io {
                    path: path.to_path_buf(),
                    source,
                })?;
                let st = SafeTensors::deserialize(&bytes)
                    .map_err(|e| ckpt_err(path, format!("not a valid safetensors file: {e}")))?;
                let (_, meta) = SafeTensors::read_metadata(&bytes)
                    .map_err(|e| ckpt_err(path, format!("bad safetensors header: {e}")))?;
                if let Some(m) = meta.metadata() {
                    for (k, v) in m {
                        self.metadata.insert(k.clone(), v.clone());
                    }
                }
                for (name, view) in st.tensors() {
                    let shape: Vec<i64> = view.shape().iter().map(|&s| s as i64).collect();
                    let kind = match view.dtype() {
                        Dtype::F32 => Kind::Float,
                        Dtype::F64 => Kind::Double,
                        Dtype::I64 => Kind::Int64,
                        Dtype::F16 => Kind::Half,
                        d => {
                            return Err(ckpt_err(
                                path,
                                format!(
                                    "tensor `{name}` has dtype {d:?}, expected F32, F16, F64 or I64"
                                ),
                            ));
                        }
                    };
                    // half-precision files (compact shipped weights) are widened to f32
                    let t = Tensor::f_from_data_size(view.data(), &shape, kind)?;
                    let t = if kind == Kind::Half {
                        t.to_kind(Kind::Float)
                    } else {
                        t
                    };
                    self.insert(path, name, t)?;
                }
            }
            _ => {
                return Err(ckpt_err(
                    path,
                    "unknown weight file type: expected a .safetensors or .npz file",
                ));
            }
        }
        self.paths.push(path.to_path_buf());
        Ok(())
    }

    pub fn get(&self, name: &str) -> Option<&Tensor> {
        self.tensors.get(name)
    }

    fn describe_paths(&self) -> PathBuf {
        let s: Vec<String> = self.paths.iter().map(|p| p.display().to_string()).collect();
        PathBuf::from(s.join(" + "))
    }

    /// Copies the tensors into `vs`'s variables of the same names. Every variable must be present
    /// with its shape; every file tensor must be a variable unless `ignore(name)` is true. On any
    /// mismatch nothing is copied and the error lists all problems.
    pub fn load_into(
        &self,
        vs: &mut VarStore,
        net: &str,
        ignore: impl Fn(&str) -> bool,
    ) -> Result<()> {
        let vars = vs.variables();
        let mut missing = Vec::new();
        let mut mis_shaped = Vec::new();
        for (name, var) in &vars {
            match self.tensors.get(name) {
                None => missing.push(name.clone()),
                Some(t) if t.size() != var.size() => {
                    mis_shaped.push((name.clone(), var.size(), t.size()))
                }
                Some(_) => {}
            }
        }
        let unexpected: Vec<String> = self
            .tensors
            .keys()
            .filter(|k| !vars.contains_key(*k) && !ignore(k))
            .cloned()
            .collect();
        missing.sort();
        mis_shaped.sort();
        if !missing.is_empty() || !mis_shaped.is_empty() || !unexpected.is_empty() {
            return Err(PriorError::WeightMismatch {
                path: self.describe_paths(),
                net: net.to_string(),
                missing,
                mis_shaped,
                unexpected,
            });
        }
        tch::no_grad(|| -> Result<()> {
            for (name, var) in &vars {
                if let Some(src) = self.tensors.get(name) {
                    let mut v = var.shallow_clone();
                    v.f_copy_(&src.to_kind(var.kind()).to_device(var.device()))?;
                }
            }
            Ok(())
        })
    }

    /// Tensors whose names start with `prefix`, with the prefix removed.
    pub fn with_prefix(&self, prefix: &str) -> BTreeMap<String, Tensor> {
        self.tensors
            .iter()
            .filter_map(|(k, v)| {
                k.strip_prefix(prefix)
                    .map(|r| (r.to_string(), v.shallow_clone()))
            })
            .collect()
    }
}

fn tensor_bytes(path: &Path, name: &str, t: &Tensor) -> Result<(Dtype, Vec<usize>, Vec<u8>)> {
    let t = t.detach().to_device(Device::Cpu).contiguous();
    let shape: Vec<usize> = t.size().iter().map(|&s| s as usize).collect();
    let flat = t.flatten(0, -1);
    let (dtype, bytes) = match t.kind() {
        Kind::Float => (
            Dtype::F32,
            Vec::<f32>::try_from(&flat)?
                .iter()
                .flat_map(|x| x.to_le_bytes())
                .collect(),
        ),
        Kind::Double => (
            Dtype::F64,
            Vec::<f64>::try_from(&flat)?
                .iter()
                .flat_map(|x| x.to_le_bytes())
                .collect(),
        ),
        Kind::Int64 => (
            Dtype::I64,
            Vec::<i64>::try_from(&flat)?
                .iter()
                .flat_map(|x| x.to_le_bytes())
                .collect(),
        ),
        Kind::Half => {
            // the raw f16 bits, via an int16 view of the same storage
            let bits = Vec::<i16>::try_from(&flat.view_dtype(Kind::Int16))?;
            (
                Dtype::F16,
                bits.iter().flat_map(|x| x.to_le_bytes()).collect(),
            )
        }
        k => {
            return Err(ckpt_err(
                path,
                format!("cannot save tensor `{name}` of kind {k:?}"),
            ));
        }
    };
    Ok((dtype, shape, bytes))
}

/// Writes `tensors` (and string `metadata`) as a `.safetensors` file, atomically.
pub fn save_safetensors(
    path: &Path,
    tensors: &BTreeMap<String, Tensor>,
    metadata: &BTreeMap<String, String>,
) -> Result<()> {
    let mut raw = Vec::with_capacity(tensors.len());
    for (name, t) in tensors {
        let (dtype, shape, bytes) = tensor_bytes(path, name, t)?;
        raw.push((name.clone(), dtype, shape, bytes));
    }
    let mut views = Vec::with_capacity(raw.len());
    for (name, dtype, shape, bytes) in &raw {
        let v = TensorView::new(*dtype, shape.clone(), bytes)
            .map_err(|e| ckpt_err(path, format!("tensor `{name}`: {e}")))?;
        views.push((name.clone(), v));
    }
    let meta: HashMap<String, String> = metadata.clone().into_iter().collect();
    let bytes = safetensors::serialize(views, if meta.is_empty() { None } else { Some(meta) })
        .map_err(|e| ckpt_err(path, format!("serialising safetensors: {e}")))?;
    lemo_io::write_atomic_bytes(path, &bytes)?;
    Ok(())
}

/// All variables of `vs` (trainable or not), by name.
pub fn var_store_tensors(vs: &VarStore) -> BTreeMap<String, Tensor> {
    vs.variables().into_iter().collect()
}

/// Saves every variable of `vs` to a `.safetensors` file, atomically.
pub fn save_var_store(vs: &VarStore, path: &Path) -> Result<()> {
    save_safetensors(path, &var_store_tensors(vs), &BTreeMap::new())
}

/// Loads the weight files into `vs`, with the full mismatch report on error.
pub fn load_var_store(vs: &mut VarStore, paths: &[PathBuf], net: &str) -> Result<()> {
    let nt = NamedTensors::read_all(paths)?;
    nt.load_into(vs, net, |n| n.ends_with("num_batches_tracked"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nets::SmoothPrior;

    #[test]
    fn safetensors_round_trip_and_metadata() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("w.safetensors");
        let vs = VarStore::new(Device::Cpu);
        let _ = SmoothPrior::encoder_only(&vs.root(), 64).expect("net");
        let mut t = var_store_tensors(&vs);
        t.insert("extra.i".into(), Tensor::from_slice(&[3i64, 4]));
        t.insert("extra.d".into(), Tensor::from_slice(&[0.25f64]));
        let meta: BTreeMap<String, String> = [("step".to_string(), "17".to_string())].into();
        save_safetensors(&path, &t, &meta).expect("save");
        let nt = NamedTensors::read(&path).expect("read");
        assert_eq!(nt.metadata.get("step").map(String::as_str), Some("17"));
        assert_eq!(nt.tensors.len(), t.len());
        for (k, v) in &t {
            let r = &nt.tensors[k];
            assert_eq!(r.kind(), v.kind(), "{k}");
            assert!(r.equal(v), "{k} differs after the round trip");
        }
        // loading into a fresh network of the same shape reproduces the weights
        let mut vs2 = VarStore::new(Device::Cpu);
        let _ = SmoothPrior::encoder_only(&vs2.root(), 64).expect("net");
        nt.load_into(&mut vs2, "enc", |n| n.starts_with("extra."))
            .expect("load");
        for (k, v) in var_store_tensors(&vs) {
            assert!(vs2.variables()[&k].equal(&v), "{k}");
        }
        // no temporary file is left behind
        assert_eq!(std::fs::read_dir(dir.path()).expect("ls").count(), 1);
    }

    #[test]
    fn mismatch_lists_missing_misshaped_and_unexpected() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("bad.safetensors");
        let vs = VarStore::new(Device::Cpu);
        let _ = SmoothPrior::encoder_only(&vs.root(), 64).expect("net");
        let mut t = var_store_tensors(&vs);
        t.remove("enc_blc3.main.2.bias");
        t.insert(
            "enc_blc1.main.0.weight".into(),
            Tensor::zeros([32, 2, 3, 3], (Kind::Float, Device::Cpu)),
        );
        t.insert(
            "enc_blc9.main.0.weight".into(),
            Tensor::zeros([1], (Kind::Float, Device::Cpu)),
        );
        save_safetensors(&path, &t, &BTreeMap::new()).expect("save");
        let mut vs2 = VarStore::new(Device::Cpu);
        let _ = SmoothPrior::encoder_only(&vs2.root(), 64).expect("net");
        let before = var_store_tensors(&vs2)["enc_blc2.main.0.weight"].copy();
        let err = load_var_store(&mut vs2, std::slice::from_ref(&path), "smooth encoder")
            .expect_err("must fail");
        match &err {
            PriorError::WeightMismatch {
                missing,
                mis_shaped,
                unexpected,
                ..
            } => {
                assert_eq!(missing, &vec!["enc_blc3.main.2.bias".to_string()]);
                assert_eq!(
                    mis_shaped,
                    &vec![(
                        "enc_blc1.main.0.weight".to_string(),
                        vec![32, 1, 3, 3],
                        vec![32, 2, 3, 3]
                    )]
                );
                assert_eq!(unexpected, &vec!["enc_blc9.main.0.weight".to_string()]);
            }
            e => panic!("wrong error {e}"),
        }
        let msg = err.to_string();
        assert!(
            msg.contains("bad.safetensors")
                && msg.contains("enc_blc3.main.2.bias")
                && msg.contains("[32, 2, 3, 3]"),
            "{msg}"
        );
        // nothing was copied
        assert!(var_store_tensors(&vs2)["enc_blc2.main.0.weight"].equal(&before));
    }

    #[test]
    fn non_finite_weights_are_refused_at_load_naming_the_file() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("nan.safetensors");
        let mut t = BTreeMap::new();
        t.insert(
            "enc.weight".to_string(),
            Tensor::from_slice(&[1.0f32, f32::NAN, 2.0]),
        );
        save_safetensors(&path, &t, &BTreeMap::new()).expect("save");
        let e = NamedTensors::read(&path).expect_err("NaN").to_string();
        assert!(
            e.contains("nan.safetensors") && e.contains("`enc.weight`") && e.contains("non-finite"),
            "{e}"
        );
        let npz = dir.path().join("inf.npz");
        let mut w = lemo_io::NpzWriter::new();
        w.add("b", lemo_io::Array::f32(&[2], vec![f32::INFINITY, 0.0]));
        w.write(&npz).expect("npz");
        let e = NamedTensors::read(&npz).expect_err("inf").to_string();
        assert!(e.contains("inf.npz") && e.contains("`b`"), "{e}");
    }

    #[test]
    fn unknown_and_corrupt_files_are_errors() {
        let dir = tempfile::tempdir().expect("tempdir");
        let p = dir.path().join("w.pkl");
        std::fs::write(&p, b"x").expect("write");
        assert!(matches!(
            NamedTensors::read(&p),
            Err(PriorError::Checkpoint { .. })
        ));
        let p = dir.path().join("w.safetensors");
        std::fs::write(&p, b"garbage!garbage!").expect("write");
        let e = NamedTensors::read(&p).expect_err("corrupt");
        assert!(e.to_string().contains("w.safetensors"), "{e}");
        assert!(NamedTensors::read(&dir.path().join("none.npz")).is_err());
    }
}
