//! `robot.tool` and `robot.tool_link`: where the operational point is, when it is not the URDF's
//! tip link (a TCP: a gripper's grasp point, a tool's end).

use std::collections::BTreeMap;

use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use serde::Deserialize;

use super::collision::RawShape;
use super::error::ConfigError;
use crate::model::{Model, ModelError};

/// The name a `robot.tool` has when it gives none.
pub const DEFAULT_TOOL_NAME: &str = "tool";

/// `robot.tool`: a fixed offset from the tip link, with collision bodies of its own.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawTool {
    /// The tool frame's name: the frame of goals and twists given in the tool frame.
    #[serde(default = "default_tool_name")]
    pub(crate) name: String,
    /// Position in the tip link's frame [m].
    #[serde(default)]
    pub(crate) xyz: [f64; 3],
    /// Orientation in the tip link's frame, fixed-axis roll-pitch-yaw as in URDF [rad].
    #[serde(default)]
    pub(crate) rpy: [f64; 3],
    /// The tool's collision bodies, in the tool frame (as `collision.links.<name>`).
    #[serde(default)]
    pub(crate) collision: Vec<RawShape>,
}

fn default_tool_name() -> String {
    DEFAULT_TOOL_NAME.to_string()
}

/// The tool frame in the tip link's frame: `xyz`, then R = Rz(yaw)·Ry(pitch)·Rx(roll) as a URDF
/// origin.
pub fn offset(xyz: [f64; 3], rpy: [f64; 3]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(xyz[0], xyz[1], xyz[2]),
        UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
    )
}

/// Put the operational point of `model` (the chain to `robot.tip`) on the configured tool, if
/// any; `chain_to` builds the chain from the base to another link of the same URDF (for
/// `tool_link`).
pub(crate) fn attach(
    model: Model,
    tool: Option<&RawTool>,
    tool_link: Option<&str>,
    chain_to: impl FnOnce(&str) -> Result<Model, ModelError>,
) -> Result<Model, ConfigError> {
    match (tool, tool_link) {
        (None, None) => Ok(model),
        (Some(_), Some(_)) => Err(ConfigError::at(
            "robot",
            "both tool and tool_link are given: give one (tool: an offset from the tip; tool_link: a URDF link fixed below the tip)",
        )),
        (Some(t), None) => model
            .with_tool(&t.name, offset(t.xyz, t.rpy))
            .map_err(|e| ConfigError::at(tool_path(&e), e.to_string())),
        (None, Some(link)) => {
            let to_tool = chain_to(link).map_err(|e| {
                ConfigError::at("robot.tool_link", e.to_string())
            })?;
            model
                .with_tool_link(to_tool)
                .map_err(|e| ConfigError::at("robot.tool_link", e.to_string()))
        }
    }
}

fn tool_path(e: &ModelError) -> &'static str {
    match e {
        ModelError::ToolName { .. } => "robot.tool.name",
        _ => "robot.tool",
    }
}

/// The tool's own collision bodies, added to `collision.links` under its name.
///
/// # Errors
/// If `collision.links` also names the tool: one place for its bodies.
pub(crate) fn merge_collision(
    tool: Option<&RawTool>,
    links: &mut BTreeMap<String, Vec<RawShape>>,
) -> Result<(), ConfigError> {
    let Some(t) = tool.filter(|t| !t.collision.is_empty()) else {
        return Ok(());
    };
    if links.contains_key(&t.name) {
        return Err(ConfigError::at(
            format!("collision.links.{}", t.name),
            format!(
                "the tool {:?} has its bodies in robot.tool.collision too: give them in one place",
                t.name
            ),
        ));
    }
    links.insert(t.name.clone(), t.collision.clone());
    Ok(())
}
