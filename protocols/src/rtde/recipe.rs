//! RTDE recipes: the variable types a controller names in its setup replies, and the
//! big-endian values of a data package laid out by a recipe.

/// An RTDE variable type.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VarType {
    /// `BOOL`, one byte.
    Bool,
    /// `UINT8`.
    Uint8,
    /// `UINT32`.
    Uint32,
    /// `UINT64`.
    Uint64,
    /// `INT32`.
    Int32,
    /// `DOUBLE`.
    Double,
    /// `VECTOR3D`, three doubles.
    Vector3d,
    /// `VECTOR6D`, six doubles.
    Vector6d,
    /// `VECTOR6INT32`.
    Vector6Int32,
    /// `VECTOR6UINT32`.
    Vector6Uint32,
}

/// A value of a [`VarType`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Value {
    /// `BOOL`.
    Bool(bool),
    /// `UINT8`.
    Uint8(u8),
    /// `UINT32`.
    Uint32(u32),
    /// `UINT64`.
    Uint64(u64),
    /// `INT32`.
    Int32(i32),
    /// `DOUBLE`.
    Double(f64),
    /// `VECTOR3D`.
    Vector3d([f64; 3]),
    /// `VECTOR6D`.
    Vector6d([f64; 6]),
    /// `VECTOR6INT32`.
    Vector6Int32([i32; 6]),
    /// `VECTOR6UINT32`.
    Vector6Uint32([u32; 6]),
}

/// Why a recipe or its values could not be read.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum RecipeError {
    /// The controller does not know a variable.
    #[error("the controller does not know the RTDE variable `{name}`")]
    NotFound {
        /// Variable name.
        name: String,
    },
    /// Another client writes this input.
    #[error("the RTDE input `{name}` is in use by another client")]
    InUse {
        /// Variable name.
        name: String,
    },
    /// A type name outside the protocol.
    #[error("unknown RTDE type `{type_name}` for `{name}`")]
    UnknownType {
        /// Variable name.
        name: String,
        /// What came back.
        type_name: String,
    },
    /// The reply names a different number of types than variables were asked for.
    #[error("asked for {asked} RTDE variables, the reply has {got} types")]
    CountMismatch {
        /// Variables asked for.
        asked: usize,
        /// Types returned.
        got: usize,
    },
    /// The data package's length does not match the recipe.
    #[error("RTDE data package of {got} bytes, the recipe needs {expected}")]
    Length {
        /// Bytes the recipe lays out.
        expected: usize,
        /// Bytes received.
        got: usize,
    },
    /// A value's type is not the recipe's.
    #[error("value for `{name}` is not of its recipe type {expected:?}")]
    WrongValue {
        /// Variable name.
        name: String,
        /// The recipe type.
        expected: VarType,
    },
}

impl VarType {
    /// The type for a protocol type name.
    pub fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "BOOL" => Self::Bool,
            "UINT8" => Self::Uint8,
            "UINT32" => Self::Uint32,
            "UINT64" => Self::Uint64,
            "INT32" => Self::Int32,
            "DOUBLE" => Self::Double,
            "VECTOR3D" => Self::Vector3d,
            "VECTOR6D" => Self::Vector6d,
            "VECTOR6INT32" => Self::Vector6Int32,
            "VECTOR6UINT32" => Self::Vector6Uint32,
            _ => return None,
        })
    }

    /// The protocol type name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Bool => "BOOL",
            Self::Uint8 => "UINT8",
            Self::Uint32 => "UINT32",
            Self::Uint64 => "UINT64",
            Self::Int32 => "INT32",
            Self::Double => "DOUBLE",
            Self::Vector3d => "VECTOR3D",
            Self::Vector6d => "VECTOR6D",
            Self::Vector6Int32 => "VECTOR6INT32",
            Self::Vector6Uint32 => "VECTOR6UINT32",
        }
    }

    /// Bytes on the wire.
    pub fn size(self) -> usize {
        match self {
            Self::Bool | Self::Uint8 => 1,
            Self::Uint32 | Self::Int32 => 4,
            Self::Uint64 | Self::Double => 8,
            Self::Vector3d | Self::Vector6Int32 | Self::Vector6Uint32 => 24,
            Self::Vector6d => 48,
        }
    }
}

impl Value {
    /// This value's type.
    pub fn var_type(&self) -> VarType {
        match self {
            Self::Bool(_) => VarType::Bool,
            Self::Uint8(_) => VarType::Uint8,
            Self::Uint32(_) => VarType::Uint32,
            Self::Uint64(_) => VarType::Uint64,
            Self::Int32(_) => VarType::Int32,
            Self::Double(_) => VarType::Double,
            Self::Vector3d(_) => VarType::Vector3d,
            Self::Vector6d(_) => VarType::Vector6d,
            Self::Vector6Int32(_) => VarType::Vector6Int32,
            Self::Vector6Uint32(_) => VarType::Vector6Uint32,
        }
    }

    fn write(&self, out: &mut Vec<u8>) {
        match self {
            Self::Bool(b) => out.push(u8::from(*b)),
            Self::Uint8(v) => out.push(*v),
            Self::Uint32(v) => out.extend_from_slice(&v.to_be_bytes()),
            Self::Uint64(v) => out.extend_from_slice(&v.to_be_bytes()),
            Self::Int32(v) => out.extend_from_slice(&v.to_be_bytes()),
            Self::Double(v) => out.extend_from_slice(&v.to_be_bytes()),
            Self::Vector3d(v) => v
                .iter()
                .for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
            Self::Vector6d(v) => v
                .iter()
                .for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
            Self::Vector6Int32(v) => v
                .iter()
                .for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
            Self::Vector6Uint32(v) => v
                .iter()
                .for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
        }
    }

    /// Read a value of type `t` from exactly `t.size()` bytes.
    fn read(t: VarType, b: &[u8]) -> Self {
        let u32_at = |i: usize| u32::from_be_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
        let u64_at = |i: usize| {
            let mut a = [0; 8];
            a.copy_from_slice(&b[i..i + 8]);
            u64::from_be_bytes(a)
        };
        let f64_at = |i: usize| f64::from_bits(u64_at(i));
        match t {
            VarType::Bool => Self::Bool(b[0] != 0),
            VarType::Uint8 => Self::Uint8(b[0]),
            VarType::Uint32 => Self::Uint32(u32_at(0)),
            VarType::Uint64 => Self::Uint64(u64_at(0)),
            VarType::Int32 => Self::Int32(u32_at(0) as i32),
            VarType::Double => Self::Double(f64_at(0)),
            VarType::Vector3d => Self::Vector3d(std::array::from_fn(|i| f64_at(8 * i))),
            VarType::Vector6d => Self::Vector6d(std::array::from_fn(|i| f64_at(8 * i))),
            VarType::Vector6Int32 => {
                Self::Vector6Int32(std::array::from_fn(|i| u32_at(4 * i) as i32))
            }
            VarType::Vector6Uint32 => Self::Vector6Uint32(std::array::from_fn(|i| u32_at(4 * i))),
        }
    }
}

/// A recipe as the controller confirmed it: id, names, types.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Recipe {
    /// Recipe id.
    pub id: u8,
    /// Variable names, in order.
    pub names: Vec<String>,
    /// Their types.
    pub types: Vec<VarType>,
}

impl Recipe {
    /// The recipe from the names asked for and the type names the controller returned;
    /// `NOT_FOUND` and `IN_USE` are errors naming the variable.
    pub fn from_reply(id: u8, names: &[String], types: &[String]) -> Result<Self, RecipeError> {
        if names.len() != types.len() {
            return Err(RecipeError::CountMismatch {
                asked: names.len(),
                got: types.len(),
            });
        }
        let mut out = Vec::with_capacity(types.len());
        for (n, t) in names.iter().zip(types) {
            out.push(match t.as_str() {
                "NOT_FOUND" => return Err(RecipeError::NotFound { name: n.clone() }),
                "IN_USE" => return Err(RecipeError::InUse { name: n.clone() }),
                s => VarType::parse(s).ok_or_else(|| RecipeError::UnknownType {
                    name: n.clone(),
                    type_name: s.to_owned(),
                })?,
            });
        }
        Ok(Self {
            id,
            names: names.to_vec(),
            types: out,
        })
    }

    /// Bytes of one data package's values.
    pub fn size(&self) -> usize {
        self.types.iter().map(|t| t.size()).sum()
    }

    /// Read a data package's values.
    pub fn decode(&self, b: &[u8]) -> Result<Vec<Value>, RecipeError> {
        if b.len() != self.size() {
            return Err(RecipeError::Length {
                expected: self.size(),
                got: b.len(),
            });
        }
        let mut at = 0;
        Ok(self
            .types
            .iter()
            .map(|&t| {
                let v = Value::read(t, &b[at..at + t.size()]);
                at += t.size();
                v
            })
            .collect())
    }

    /// Lay out values by the recipe.
    pub fn encode(&self, values: &[Value]) -> Result<Vec<u8>, RecipeError> {
        if values.len() != self.types.len() {
            return Err(RecipeError::CountMismatch {
                asked: self.types.len(),
                got: values.len(),
            });
        }
        let mut out = Vec::with_capacity(self.size());
        for ((v, t), n) in values.iter().zip(&self.types).zip(&self.names) {
            if v.var_type() != *t {
                return Err(RecipeError::WrongValue {
                    name: n.clone(),
                    expected: *t,
                });
            }
            v.write(&mut out);
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn s(v: &[&str]) -> Vec<String> {
        v.iter().map(|x| (*x).to_owned()).collect()
    }

    #[test]
    fn values_round_trip_big_endian() {
        let names = s(&[
            "timestamp",
            "actual_q",
            "robot_mode",
            "runtime_state",
            "bits",
        ]);
        let types = s(&["DOUBLE", "VECTOR6D", "INT32", "UINT32", "UINT64"]);
        let r = Recipe::from_reply(1, &names, &types).unwrap();
        assert_eq!(r.size(), 8 + 48 + 4 + 4 + 8);
        let v = [
            Value::Double(12.5),
            Value::Vector6d([0.0, -1.5, 1.0, 2.0, -3.0, 0.25]),
            Value::Int32(-1),
            Value::Uint32(2),
            Value::Uint64(u64::MAX - 1),
        ];
        let b = r.encode(&v).unwrap();
        assert_eq!(&b[..8], &12.5f64.to_be_bytes());
        assert_eq!(&b[56..60], &[0xff; 4]);
        assert_eq!(r.decode(&b).unwrap(), v);
        assert!(matches!(
            r.decode(&b[1..]),
            Err(RecipeError::Length {
                expected: 72,
                got: 71
            })
        ));
        assert!(matches!(
            r.encode(&[Value::Bool(true); 5]),
            Err(RecipeError::WrongValue { .. })
        ));
    }

    #[test]
    fn unknown_and_used_variables_are_named() {
        let e = Recipe::from_reply(
            1,
            &s(&["timestamp", "nonsense"]),
            &s(&["DOUBLE", "NOT_FOUND"]),
        );
        assert_eq!(
            e,
            Err(RecipeError::NotFound {
                name: "nonsense".into()
            })
        );
        let e = Recipe::from_reply(0, &s(&["input_int_register_24"]), &s(&["IN_USE"]));
        assert!(matches!(e, Err(RecipeError::InUse { .. })));
        let e = Recipe::from_reply(1, &s(&["a"]), &s(&["DOUBLE", "DOUBLE"]));
        assert!(matches!(e, Err(RecipeError::CountMismatch { .. })));
        for t in [
            "BOOL",
            "UINT8",
            "UINT32",
            "UINT64",
            "INT32",
            "DOUBLE",
            "VECTOR3D",
            "VECTOR6D",
            "VECTOR6INT32",
            "VECTOR6UINT32",
        ] {
            assert_eq!(VarType::parse(t).unwrap().name(), t);
        }
    }
}
