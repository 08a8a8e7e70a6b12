//! Marker sets in the LEMO/SOMA JSON layout: `{"markersets": [{"indices": {name: vertex_id, …}}]}`.
//! The marker order is the key order of the file. A marker's position is its vertex's position.

use std::path::Path;

use tch::Tensor;

use crate::error::{BodyError, Result};

/// Named body-surface markers, each on one mesh vertex.
#[derive(Clone, Debug, PartialEq)]
pub struct MarkerSet {
    pub names: Vec<String>,
    pub vertex_ids: Vec<i64>,
}

impl MarkerSet {
    /// Reads a marker JSON file and checks every vertex id against `num_vertices`.
    pub fn load(path: impl AsRef<Path>, num_vertices: usize) -> Result<MarkerSet> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| lemo_io::IoError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_json(&text, path, num_vertices)
    }

    /// Parses marker JSON; `path` is used in messages.
    pub fn from_json(text: &str, path: &Path, num_vertices: usize) -> Result<MarkerSet> {
        let fmt = |message: String| BodyError::MarkerFormat {
            path: path.to_path_buf(),
            message,
        };
        // serde_json's `preserve_order` is not enabled workspace-wide, so read the key order from
        // the token stream: a map visitor sees entries in file order.
        let root: MarkerFile = serde_json::from_str(text).map_err(|e| {
            fmt(format!(
                "expected {{\"markersets\": [{{\"indices\": {{name: vertex id}}}}]}}: {e}"
            ))
        })?;
        let first = root
            .markersets
            .into_iter()
            .next()
            .ok_or_else(|| fmt("`markersets` is empty".into()))?;
        if first.indices.0.is_empty() {
            return Err(fmt("`markersets[0].indices` is empty".into()));
        }
        let mut names = Vec::with_capacity(first.indices.0.len());
        let mut vertex_ids = Vec::with_capacity(first.indices.0.len());
        for (name, id) in first.indices.0 {
            if id < 0 || id as usize >= num_vertices {
                return Err(BodyError::MarkerOutOfRange {
                    path: path.to_path_buf(),
                    marker: name,
                    id,
                    num_vertices,
                });
            }
            if names.contains(&name) {
                return Err(fmt(format!("marker `{name}` appears twice")));
            }
            names.push(name);
            vertex_ids.push(id);
        }
        Ok(MarkerSet { names, vertex_ids })
    }

    pub fn len(&self) -> usize {
        self.names.len()
    }
    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }
    /// Index of a marker by name.
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }
    /// Marker positions `[B, M, 3]` from vertices `[B, V, 3]` (differentiable).
    pub fn positions(&self, vertices: &Tensor) -> Tensor {
        let ids = Tensor::from_slice(&self.vertex_ids).to_device(vertices.device());
        vertices.index_select(1, &ids)
    }
    /// Writes the set in the LEMO/SOMA JSON layout.
    pub fn to_json(&self) -> String {
        let entries: Vec<String> = self
            .names
            .iter()
            .zip(&self.vertex_ids)
            .map(|(n, i)| format!("      {}: {i}", serde_json::Value::from(n.as_str())))
            .collect();
        format!(
            "{{\n  \"gender\": \"unknown\",\n  \"markersets\": [\n    {{\n      \"distance_from_skin\": 0.0095,\n      \"indices\": {{\n{}\n      }},\n      \"marker_radius\": 0.0095,\n      \"type\": \"body\"\n    }}\n  ]\n}}\n",
            entries
                .iter()
                .map(|e| format!("  {e}"))
                .collect::<Vec<_>>()
                .join(",\n")
        )
    }
}

#[derive(serde::Deserialize)]
struct MarkerFile {
    markersets: Vec<MarkerEntry>,
}

#[derive(serde::Deserialize)]
struct MarkerEntry {
    indices: OrderedIndices,
}

/// `name → id` in file order.
struct OrderedIndices(Vec<(String, i64)>);

impl<'de> serde::Deserialize<'de> for OrderedIndices {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = OrderedIndices;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("an object of marker name -> integer vertex id")
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(
                self,
                mut m: A,
            ) -> std::result::Result<OrderedIndices, A::Error> {
                let mut out = Vec::new();
                while let Some((k, v)) = m.next_entry::<String, i64>()? {
                    out.push((k, v));
                }
                Ok(OrderedIndices(out))
            }
        }
        d.deserialize_map(V)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    fn fixture(name: &str) -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../../fixtures/lemo")
            .join(name)
    }

    #[test]
    fn shipped_sets_keep_file_order() {
        let m = MarkerSet::load(fixture("SSM2.json"), 10475).unwrap();
        assert_eq!(m.len(), 67);
        assert_eq!((m.names[0].as_str(), m.vertex_ids[0]), ("C7", 3832));
        assert_eq!((m.names[16].as_str(), m.vertex_ids[16]), ("LHEE", 8846));
        assert_eq!((m.names[66].as_str(), m.vertex_ids[66]), ("RBHD", 3066));
        let h = MarkerSet::load(fixture("SSM2_withhand.json"), 10475).unwrap();
        assert_eq!(h.len(), 81);
        assert_eq!(&h.names[..67], &m.names[..]);
        assert_eq!((h.names[80].as_str(), h.vertex_ids[80]), ("RTHM4", 8082));
        // round trip through our writer
        let back = MarkerSet::from_json(&h.to_json(), Path::new("x.json"), 10475).unwrap();
        assert_eq!(back, h);
    }

    #[test]
    fn bad_marker_files_are_reported() {
        let e = MarkerSet::load(fixture("SSM2.json"), 5000)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("SSM2.json") && e.contains("but the model has 5000 vertices"),
            "{e}"
        );
        let p = Path::new("m.json");
        let e = MarkerSet::from_json("{\"markersets\": []}", p, 10)
            .unwrap_err()
            .to_string();
        assert!(e.contains("m.json") && e.contains("empty"), "{e}");
        let e = MarkerSet::from_json("{\"markersets\": [{\"indices\": {\"A\": \"x\"}}]}", p, 10)
            .unwrap_err()
            .to_string();
        assert!(e.contains("m.json"), "{e}");
        let e = MarkerSet::from_json(
            "{\"markersets\": [{\"indices\": {\"A\": 1, \"A\": 2}}]}",
            p,
            10,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("appears twice"), "{e}");
    }
}
