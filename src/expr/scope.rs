//! The data-driven scope: what identifiers mean and what members feature kinds have.
//!
//! Nothing about vertices, faces or edges is hard-wired in the expression layer: the
//! library declares its feature kinds ([`KindDef`]) and the caller binds identifiers
//! to features, constants or quantifier values ([`Binding`]) through a [`Scope`].

use std::collections::BTreeMap;
use std::fmt;

/// The frame a vec3 value is expressed in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Frame {
    /// The moving gripper frame `{g}` (object vertices, object faces, gripper axes).
    Gripper,
    /// The static world frame `{w}` (environment faces and vertices).
    World,
    /// A frame-free vector (a numeric constant such as `vec3(0, 0, 1)`); it combines
    /// with either frame.
    Free,
}

impl Frame {
    /// The notation used in messages: `{g}`, `{w}`, `frame-free`.
    pub fn label(self) -> &'static str {
        match self {
            Frame::Gripper => "{g}",
            Frame::World => "{w}",
            Frame::Free => "frame-free",
        }
    }

    /// Parse the notation used in library files: `g`/`{g}`/`gripper`, `w`/`{w}`/`world`,
    /// `none`/`free`.
    pub fn from_name(s: &str) -> Option<Frame> {
        match s {
            "g" | "{g}" | "gripper" => Some(Frame::Gripper),
            "w" | "{w}" | "world" => Some(Frame::World),
            "none" | "free" => Some(Frame::Free),
            _ => None,
        }
    }

    /// The frame of a combination of two vec3 values, or `None` when `{g}` meets `{w}`.
    pub fn join(self, other: Frame) -> Option<Frame> {
        match (self, other) {
            (Frame::Free, f) | (f, Frame::Free) => Some(f),
            (a, b) if a == b => Some(a),
            _ => None,
        }
    }
}

impl fmt::Display for Frame {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.label())
    }
}

/// How a member of a feature kind is defined.
#[derive(Clone, Debug, PartialEq)]
pub enum MemberDef {
    /// The scalar parameter with this index in the kind's parameter block
    /// (e.g. `x` = 0 of a vertex, `d` = 3 of a face).
    Param(usize),
    /// A vec3 made of three parameters (e.g. `p` = `[0, 1, 2]` of a vertex, `n` =
    /// `[0, 1, 2]` of a face), in the kind's frame.
    Vec3([usize; 3]),
    /// A member defined by an expression over the kind's parts, its own parameters'
    /// members and constants, e.g. `dir = b.p - a.p` for an edge with parts `a`, `b`.
    /// Identifiers in the expression resolve, in order, to: the kind's parts, the
    /// kind's other members, then constants of the surrounding scope.
    Derived(String),
}

/// One member of a kind.
#[derive(Clone, Debug, PartialEq)]
pub struct Member {
    /// The member name (`p`, `x`, `n`, `dir`, ...).
    pub name: String,
    /// Its definition.
    pub def: MemberDef,
}

/// A feature kind declared by a library.
#[derive(Clone, Debug, PartialEq)]
pub struct KindDef {
    /// Kind name (`vertex`, `face`, `edge`, ...).
    pub name: String,
    /// Frame of the kind's vec3 members built from parameters.
    pub frame: Frame,
    /// Primitive parameter names in block order (`[px, py, pz]`, `[a, b, c, d]`); empty
    /// for a kind made only of parts. A feature with parameters occupies a slot whose
    /// offset locates parameter `i` at `x[offset + i]`.
    pub params: Vec<String>,
    /// Named sub-features `(part name, part kind)` of a derived kind, e.g.
    /// `[(a, vertex), (b, vertex)]` for an edge.
    pub parts: Vec<(String, String)>,
    /// The members usable as `feature.member`.
    pub members: Vec<Member>,
}

impl KindDef {
    /// The member with this name.
    pub fn member(&self, name: &str) -> Option<&Member> {
        self.members.iter().find(|m| m.name == name)
    }
    /// Index of the part with this name.
    pub fn part(&self, name: &str) -> Option<usize> {
        self.parts.iter().position(|(n, _)| n == name)
    }
}

/// A concrete feature: a kind plus where its parameters live.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FeatureBinding {
    /// The feature's kind name.
    pub kind: String,
    /// The slot holding its parameters (`None` for a kind without parameters).
    pub slot: Option<usize>,
    /// Its parts, in the order of [`KindDef::parts`].
    pub parts: Vec<FeatureBinding>,
}

impl FeatureBinding {
    /// A feature with its own parameter block in `slot` (a vertex, a face).
    pub fn primitive(kind: impl Into<String>, slot: usize) -> FeatureBinding {
        FeatureBinding {
            kind: kind.into(),
            slot: Some(slot),
            parts: Vec::new(),
        }
    }
    /// A feature made of other features (an edge from two vertices).
    pub fn derived(kind: impl Into<String>, parts: Vec<FeatureBinding>) -> FeatureBinding {
        FeatureBinding {
            kind: kind.into(),
            slot: None,
            parts,
        }
    }
}

/// What an identifier means.
#[derive(Clone, Debug, PartialEq)]
pub enum Binding {
    /// A feature (possibly a quantifier variable bound to an existing feature).
    Feature(FeatureBinding),
    /// A scalar constant.
    Scalar(f64),
    /// A vec3 constant in a frame (e.g. the gripper axes `ex`, `ey`, `ez` in `{g}`, or
    /// a quantifier variable ranging over them).
    Vec3 {
        /// The components.
        value: [f64; 3],
        /// Its frame.
        frame: Frame,
    },
}

/// Name resolution for the checker and compiler (implemented by the library layer).
pub trait Scope {
    /// The meaning of identifier `name`, or `None` if it is unknown.
    fn resolve(&self, name: &str) -> Option<Binding>;
    /// The definition of kind `name`.
    fn kind(&self, name: &str) -> Option<&KindDef>;
    /// All identifier names in scope (for "did you mean" suggestions).
    fn names(&self) -> Vec<String>;
    /// All kind names (for hints such as "`n` is a member of kind `face`").
    fn kind_names(&self) -> Vec<String> {
        Vec::new()
    }
}

/// A ready-made [`Scope`]: a map of names and a map of kinds.
#[derive(Clone, Debug, Default)]
pub struct MapScope {
    /// Identifier bindings.
    pub bindings: BTreeMap<String, Binding>,
    /// Kind definitions.
    pub kinds: BTreeMap<String, KindDef>,
}

impl MapScope {
    /// An empty scope.
    pub fn new() -> MapScope {
        MapScope::default()
    }

    /// A scope holding the built-in constants [`builtin_constants`].
    pub fn with_builtins() -> MapScope {
        let mut s = MapScope::new();
        for (n, b) in builtin_constants() {
            s.bindings.insert(n.to_string(), b);
        }
        s
    }

    /// Declare a kind.
    pub fn add_kind(&mut self, kind: KindDef) -> &mut Self {
        self.kinds.insert(kind.name.clone(), kind);
        self
    }

    /// Bind a name.
    pub fn bind(&mut self, name: impl Into<String>, b: Binding) -> &mut Self {
        self.bindings.insert(name.into(), b);
        self
    }

    /// Bind `name` to a primitive feature of `kind` in `slot`.
    pub fn bind_feature(&mut self, name: impl Into<String>, kind: &str, slot: usize) -> &mut Self {
        self.bind(
            name,
            Binding::Feature(FeatureBinding::primitive(kind, slot)),
        )
    }
}

impl Scope for MapScope {
    fn resolve(&self, name: &str) -> Option<Binding> {
        self.bindings.get(name).cloned()
    }
    fn kind(&self, name: &str) -> Option<&KindDef> {
        self.kinds.get(name)
    }
    fn names(&self) -> Vec<String> {
        self.bindings.keys().cloned().collect()
    }
    fn kind_names(&self) -> Vec<String> {
        self.kinds.keys().cloned().collect()
    }
}

/// Constants every library may use: the gripper axes `ex`, `ey`, `ez` (unit vectors
/// in `{g}`) and the world axes `wx`, `wy`, `wz` (unit vectors in `{w}`).
pub fn builtin_constants() -> Vec<(&'static str, Binding)> {
    let axis = |i: usize, frame: Frame| {
        let mut value = [0.0; 3];
        value[i] = 1.0;
        Binding::Vec3 { value, frame }
    };
    vec![
        ("ex", axis(0, Frame::Gripper)),
        ("ey", axis(1, Frame::Gripper)),
        ("ez", axis(2, Frame::Gripper)),
        ("wx", axis(0, Frame::World)),
        ("wy", axis(1, Frame::World)),
        ("wz", axis(2, Frame::World)),
    ]
}

/// The kinds of the paper's polyhedral library, as a library would declare them:
/// object `vertex` (`x, y, z`, vec3 `p`, in `{g}`), environment `face` (`a, b, c, d`,
/// vec3 `n`, in `{w}`), object `edge` (parts `a`, `b`: vertices; `dir = b.p - a.p`,
/// `p = a.p`). Used by tests and as a reference for library authors.
pub fn polyhedral_kinds() -> Vec<KindDef> {
    let p = |n: &str, i: usize| Member {
        name: n.to_string(),
        def: MemberDef::Param(i),
    };
    vec![
        KindDef {
            name: "vertex".into(),
            frame: Frame::Gripper,
            params: vec!["px".into(), "py".into(), "pz".into()],
            parts: vec![],
            members: vec![
                Member {
                    name: "p".into(),
                    def: MemberDef::Vec3([0, 1, 2]),
                },
                p("x", 0),
                p("y", 1),
                p("z", 2),
            ],
        },
        KindDef {
            name: "face".into(),
            frame: Frame::World,
            params: vec!["a".into(), "b".into(), "c".into(), "d".into()],
            parts: vec![],
            members: vec![
                Member {
                    name: "n".into(),
                    def: MemberDef::Vec3([0, 1, 2]),
                },
                p("a", 0),
                p("b", 1),
                p("c", 2),
                p("d", 3),
            ],
        },
        KindDef {
            name: "edge".into(),
            frame: Frame::Gripper,
            params: vec![],
            parts: vec![("a".into(), "vertex".into()), ("b".into(), "vertex".into())],
            members: vec![
                Member {
                    name: "dir".into(),
                    def: MemberDef::Derived("b.p - a.p".into()),
                },
                Member {
                    name: "p".into(),
                    def: MemberDef::Derived("a.p".into()),
                },
            ],
        },
    ]
}
