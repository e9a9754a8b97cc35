//! The check of an OPC UA map against the servers, before any command: every robot's
//! object exists and is an object; its `Start`, `Phase` and `At` (found by browse name
//! under it, unless the map gives their NodeIds) exist, `Start` is a method whose
//! input arguments, if the server says them, are an Int64 and a String, and `Phase`
//! and `At` are String variables. Each refusal names the robot, the node and what was
//! found there.

use std::str::FromStr;

use opcua::client::Session;
use opcua::types::{
    Argument, AttributeId, BrowseDescription, BrowseDirection, BrowseResultMask, DataTypeId,
    NodeId, ReadValueId, ReferenceTypeId, TimestampsToReturn, Variant,
};

use crate::commands::bridge::map::OpcuaRobot;

/// A robot's nodes, checked.
#[derive(Clone, Debug)]
pub struct Nodes {
    pub object: NodeId,
    pub start: NodeId,
    pub phase: NodeId,
    pub at: NodeId,
}

/// A NodeId of the map (`ns=2;s=Cell/R00`, `i=85`, …).
pub fn parse_node(robot: &str, key: &str, text: &str) -> Result<NodeId, String> {
    NodeId::from_str(text).map_err(|_| {
        format!(
            "robot `{robot}`: `{key}` `{text}` is not a NodeId (write it as ns=2;s=NAME or ns=2;i=NUMBER)"
        )
    })
}

fn class_name(c: i32) -> String {
    match c {
        1 => "an Object".into(),
        2 => "a Variable".into(),
        4 => "a Method".into(),
        8 => "an ObjectType".into(),
        16 => "a VariableType".into(),
        32 => "a ReferenceType".into(),
        64 => "a DataType".into(),
        128 => "a View".into(),
        other => format!("of node class {other}"),
    }
}

fn type_name(t: &NodeId) -> String {
    let known = [
        (DataTypeId::Boolean, "Boolean"),
        (DataTypeId::Int16, "Int16"),
        (DataTypeId::Int32, "Int32"),
        (DataTypeId::Int64, "Int64"),
        (DataTypeId::UInt16, "UInt16"),
        (DataTypeId::UInt32, "UInt32"),
        (DataTypeId::UInt64, "UInt64"),
        (DataTypeId::Float, "Float"),
        (DataTypeId::Double, "Double"),
        (DataTypeId::String, "String"),
        (DataTypeId::DateTime, "DateTime"),
        (DataTypeId::ByteString, "ByteString"),
        (DataTypeId::LocalizedText, "LocalizedText"),
    ];
    for (id, name) in known {
        if *t == id {
            return format!("{name} ({t})");
        }
    }
    t.to_string()
}

async fn read(
    session: &Session,
    ids: &[(NodeId, AttributeId)],
) -> Result<Vec<opcua::types::DataValue>, String> {
    let req: Vec<ReadValueId> = ids
        .iter()
        .map(|(n, a)| ReadValueId {
            node_id: n.clone(),
            attribute_id: *a as u32,
            ..Default::default()
        })
        .collect();
    session
        .read(&req, TimestampsToReturn::Neither, 0.0)
        .await
        .map_err(|e| format!("reading the map's nodes: {e}"))
}

/// The forward references of `node` of `reference` type (and its subtypes): browse
/// name and target.
async fn children(
    session: &Session,
    node: &NodeId,
    reference: ReferenceTypeId,
) -> Result<Vec<(String, NodeId)>, String> {
    let d = BrowseDescription {
        node_id: node.clone(),
        browse_direction: BrowseDirection::Forward,
        reference_type_id: reference.into(),
        include_subtypes: true,
        node_class_mask: 0,
        result_mask: BrowseResultMask::All as u32,
    };
    let r = session
        .browse(&[d], 1000, None)
        .await
        .map_err(|e| format!("browsing `{node}`: {e}"))?;
    let refs = r
        .into_iter()
        .next()
        .and_then(|b| b.references)
        .unwrap_or_default();
    Ok(refs
        .into_iter()
        .map(|r| (r.browse_name.name.as_ref().to_string(), r.node_id.node_id))
        .collect())
}

fn node_class(v: &opcua::types::DataValue) -> Option<i32> {
    match &v.value {
        Some(Variant::Int32(c)) => Some(*c),
        _ => None,
    }
}

/// Find and check one robot's nodes on `endpoint` (for the messages).
pub async fn resolve(
    session: &Session,
    endpoint: &str,
    robot: &str,
    map: &OpcuaRobot,
) -> Result<Nodes, String> {
    let object = parse_node(robot, "object", &map.object)?;
    let given = |key: &str, v: &Option<String>| -> Result<Option<NodeId>, String> {
        v.as_deref().map(|t| parse_node(robot, key, t)).transpose()
    };
    let (start, phase, at) = (
        given("start", &map.start)?,
        given("phase", &map.phase)?,
        given("at", &map.at)?,
    );
    let v = read(session, &[(object.clone(), AttributeId::NodeClass)]).await?;
    let found = v.first().and_then(node_class);
    match found {
        Some(1) => {}
        Some(c) => {
            return Err(format!(
                "robot `{robot}`: `object` `{object}` on {endpoint} is {}, not an Object",
                class_name(c)
            ));
        }
        None => {
            let status = v.first().map(|d| d.status()).unwrap_or_default();
            return Err(format!(
                "robot `{robot}`: `object` `{object}` does not exist on {endpoint} ({status})"
            ));
        }
    }
    let mut kids = None;
    let mut find = async |name: &str, given: Option<NodeId>| -> Result<NodeId, String> {
        if let Some(n) = given {
            return Ok(n);
        }
        if kids.is_none() {
            kids = Some(children(session, &object, ReferenceTypeId::HierarchicalReferences).await?);
        }
        let k = kids.as_deref().unwrap_or_default();
        k.iter()
            .find(|(n, _)| n == name)
            .map(|(_, id)| id.clone())
            .ok_or_else(|| {
                let names: Vec<&str> = k.iter().map(|(n, _)| n.as_str()).collect();
                format!(
                    "robot `{robot}`: object `{object}` on {endpoint} has no child with browse name `{name}` (it has: {}); give the node's NodeId as `{}` in the map",
                    if names.is_empty() { "nothing".to_string() } else { names.join(", ") },
                    name.to_lowercase()
                )
            })
    };
    let start = find("Start", start).await?;
    let phase = find("Phase", phase).await?;
    let at = find("At", at).await?;
    let v = read(
        session,
        &[
            (start.clone(), AttributeId::NodeClass),
            (phase.clone(), AttributeId::NodeClass),
            (phase.clone(), AttributeId::DataType),
            (at.clone(), AttributeId::NodeClass),
            (at.clone(), AttributeId::DataType),
        ],
    )
    .await?;
    let want = [
        ("start", &start, 4, &v[0], None),
        ("phase", &phase, 2, &v[1], Some(&v[2])),
        ("at", &at, 2, &v[3], Some(&v[4])),
    ];
    for (key, id, class, got, dtype) in want {
        match node_class(got) {
            None => {
                return Err(format!(
                    "robot `{robot}`: `{key}` `{id}` does not exist on {endpoint} ({})",
                    got.status()
                ));
            }
            Some(c) if c != class => {
                return Err(format!(
                    "robot `{robot}`: `{key}` `{id}` on {endpoint} is {}, not {}",
                    class_name(c),
                    class_name(class)
                ));
            }
            _ => {}
        }
        if let Some(d) = dtype {
            let t = match &d.value {
                Some(Variant::NodeId(t)) => (**t).clone(),
                _ => NodeId::null(),
            };
            if t != DataTypeId::String {
                return Err(format!(
                    "robot `{robot}`: `{key}` `{id}` on {endpoint} is a variable of data type {}, not String",
                    type_name(&t)
                ));
            }
        }
    }
    check_arguments(session, endpoint, robot, &start).await?;
    Ok(Nodes {
        object,
        start,
        phase,
        at,
    })
}

/// `Start`'s input arguments, when the server says them: an Int64 and a String.
async fn check_arguments(
    session: &Session,
    endpoint: &str,
    robot: &str,
    start: &NodeId,
) -> Result<(), String> {
    let props = children(session, start, ReferenceTypeId::HasProperty).await?;
    let Some((_, args)) = props.iter().find(|(n, _)| n == "InputArguments") else {
        return Ok(());
    };
    let v = read(session, &[(args.clone(), AttributeId::Value)]).await?;
    let types: Vec<NodeId> = match v.first().and_then(|d| d.value.clone()) {
        Some(Variant::Array(a)) => a
            .values
            .iter()
            .map(|x| match x {
                Variant::ExtensionObject(e) => e
                    .inner_as::<Argument>()
                    .map(|a| a.data_type.clone())
                    .unwrap_or_default(),
                _ => NodeId::null(),
            })
            .collect(),
        _ => Vec::new(),
    };
    let want = [
        NodeId::from(DataTypeId::Int64),
        NodeId::from(DataTypeId::String),
    ];
    if types != want {
        let got: Vec<String> = types.iter().map(type_name).collect();
        return Err(format!(
            "robot `{robot}`: `start` `{start}` on {endpoint} takes ({}), not (Int64 id, String target)",
            got.join(", ")
        ));
    }
    Ok(())
}
