//! Property test of the study parser (issue #11): every committed study file, mutated at a random
//! key (a wrong type, an extreme number, an odd name, an unknown key, a missing key), is either
//! read and validated or refused with a message that names a key of the file. Never a panic, and
//! a file name that would leave the output folder is always refused.

use std::path::{Path, PathBuf};

use proptest::prelude::*;
use toml::Value;

use crank_inerter::study::{error_chain, StudyFile};

fn studies() -> Vec<(PathBuf, Value)> {
    let mut v: Vec<(PathBuf, Value)> = std::fs::read_dir("studies")
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .map(|p| {
            let text = std::fs::read_to_string(&p).unwrap();
            let value: Value = toml::from_str(&text).unwrap();
            (p, value)
        })
        .collect();
    v.sort_by(|a, b| a.0.cmp(&b.0));
    v
}

/// Every path to a leaf (or an array of tables' element) of a TOML document, and every key name.
fn leaves(v: &Value, prefix: &mut Vec<Step>, out: &mut Vec<Vec<Step>>, keys: &mut Vec<String>) {
    match v {
        Value::Table(t) => {
            for (k, child) in t {
                keys.push(k.clone());
                prefix.push(Step::Key(k.clone()));
                out.push(prefix.clone());
                leaves(child, prefix, out, keys);
                prefix.pop();
            }
        }
        Value::Array(a) => {
            for (i, child) in a.iter().enumerate() {
                if child.is_table() {
                    prefix.push(Step::Index(i));
                    leaves(child, prefix, out, keys);
                    prefix.pop();
                }
            }
        }
        _ => {}
    }
}

#[derive(Debug, Clone)]
enum Step {
    Key(String),
    Index(usize),
}

fn at<'a>(v: &'a mut Value, path: &[Step]) -> Option<&'a mut Value> {
    let mut cur = v;
    for s in path {
        cur = match s {
            Step::Key(k) => cur.as_table_mut()?.get_mut(k)?,
            Step::Index(i) => cur.as_array_mut()?.get_mut(*i)?,
        };
    }
    Some(cur)
}

/// What a mutation puts in place of a value.
#[derive(Debug, Clone)]
enum Mutation {
    Replace(Value),
    Remove,
    AddUnknown,
}

const ODD_NAMES: [&str; 7] = [
    "../../escape",
    "/tmp/escape",
    "",
    "a/b",
    "..",
    ".hidden",
    "a\u{0}b",
];

fn mutation() -> impl Strategy<Value = Mutation> {
    let numbers = prop_oneof![
        Just(1e300),
        Just(-1e300),
        Just(0.0),
        Just(-1.0),
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(1e-300),
        any::<f64>(),
    ];
    prop_oneof![
        numbers.prop_map(|x| Mutation::Replace(Value::Float(x))),
        prop_oneof![
            Just(-3i64),
            Just(0),
            Just(1_000_000_000_000),
            Just(i64::MIN)
        ]
        .prop_map(|i| Mutation::Replace(Value::Integer(i))),
        proptest::sample::select(ODD_NAMES.to_vec())
            .prop_map(|s| Mutation::Replace(Value::String(s.into()))),
        Just(Mutation::Replace(Value::Boolean(true))),
        Just(Mutation::Replace(Value::Array(vec![Value::Integer(1)]))),
        Just(Mutation::Replace(Value::Table(Default::default()))),
        Just(Mutation::Remove),
        Just(Mutation::AddUnknown),
    ]
}

fn apply(doc: &mut Value, path: &[Step], m: &Mutation) {
    let (last, parent) = path.split_last().expect("a path to a key");
    let Some(parent) = at(doc, parent) else {
        return;
    };
    let Step::Key(k) = last else { return };
    let Some(t) = parent.as_table_mut() else {
        return;
    };
    match m {
        Mutation::Replace(v) => {
            t.insert(k.clone(), v.clone());
        }
        Mutation::Remove => {
            t.remove(k);
        }
        Mutation::AddUnknown => {
            t.insert("unknown_key_zz".into(), Value::Integer(1));
        }
    }
}

fn read(dir: &Path, name: &str, doc: &Value) -> Option<Result<(), String>> {
    let text = toml::to_string(doc).ok()?;
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    Some(
        StudyFile::read(&path)
            .map(|_| ())
            .map_err(|e| error_chain(&e)),
    )
}

proptest! {
    // 300 cases in CI; PROPTEST_CASES asks for a longer hunt.
    #![proptest_config(ProptestConfig {
        cases: std::env::var("PROPTEST_CASES").ok().and_then(|c| c.parse().ok()).unwrap_or(300),
        ..ProptestConfig::default()
    })]

    #[test]
    fn a_mutated_study_is_read_or_refused_naming_a_key(
        file in 0usize..64,
        leaf in 0usize..4096,
        m in mutation(),
    ) {
        let all = studies();
        let (path, original) = &all[file % all.len()];
        let mut paths = Vec::new();
        let mut keys = Vec::new();
        leaves(original, &mut Vec::new(), &mut paths, &mut keys);
        let chosen = &paths[leaf % paths.len()];
        let mut doc = original.clone();
        apply(&mut doc, chosen, &m);
        let dir = std::env::temp_dir().join(format!("crank-fuzz-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        // A design-space map resolves its problem next to itself.
        let _ = std::fs::copy("studies/design.toml", dir.join("design.toml"));
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        let Some(outcome) = read(&dir, &name, &doc) else {
            return Ok(()); // not expressible as TOML (e.g. a NUL in a key)
        };
        let leaf_key = match chosen.last() { Some(Step::Key(k)) => k.clone(), _ => String::new() };
        match outcome {
            Ok(()) => {
                // A name that would leave the output folder is never accepted.
                if let Mutation::Replace(Value::String(s)) = &m {
                    prop_assert!(
                        !(leaf_key == "name" && ODD_NAMES.contains(&s.as_str())),
                        "{name}: `name` = {s:?} accepted"
                    );
                }
            }
            Err(msg) => {
                keys.push("unknown_key_zz".into());
                let names_a_key = keys.iter().any(|k| msg.contains(k.as_str()));
                prop_assert!(names_a_key, "{name}, {chosen:?} <- {m:?}: {msg}");
                for debug in ["Some(", "None", "untagged enum"] {
                    prop_assert!(!msg.contains(debug), "Debug text in: {msg}");
                }
            }
        }
    }
}
