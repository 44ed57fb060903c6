//! URDF text as the field writes it, made into what urdf-rs reads. ROS's
//! tools accept files that urdf-rs refuses; each repair here is the reading
//! ROS gives the file, and each is reported as a warning:
//!
//! - a `<limit>` without `effort` or `velocity` (urdf_parser_py reads it;
//!   dexwm uses neither): 0 is assumed;
//! - an element given twice where the format allows one (a second
//!   `<material>` or `<origin>` of a visual, a second `<axis>` of a joint):
//!   the first is used, as urdfdom's `FirstChildElement` does;
//! - a link that joints name as their parent but that is never defined, where
//!   it would be the tree's root (most often `world`): an empty link is added,
//!   as urdfdom's own error message advises.

use std::collections::HashSet;

/// Children of which the URDF format allows one per parent element.
const SINGLE: &[(&str, &[&str])] = &[
    ("visual", &["origin", "geometry", "material"]),
    ("collision", &["origin", "geometry"]),
    ("inertial", &["origin", "mass", "inertia"]),
    ("joint", &["origin", "parent", "child", "axis", "limit", "dynamics", "calibration", "mimic", "safety_controller"]),
];

/// Text edits: insert at a byte offset, or delete a byte range.
enum Edit {
    Insert(usize, String),
    Delete(std::ops::Range<usize>),
}

impl Edit {
    fn at(&self) -> usize {
        match self {
            Self::Insert(at, _) => *at,
            Self::Delete(r) => r.start,
        }
    }
}

/// The text with its repairs, and one warning per repair. Text that is not
/// XML is returned as it is, for urdf-rs to report.
pub fn normalise(text: &str) -> (String, Vec<String>) {
    let Ok(doc) = roxmltree::Document::parse(text) else {
        return (text.to_string(), Vec::new());
    };
    let robot = doc.root_element();
    let mut edits = Vec::new();
    let mut warnings = Vec::new();
    let name_of = |n: roxmltree::Node<'_, '_>| n.attribute("name").unwrap_or("?").to_string();

    for node in robot.descendants().filter(|n| n.is_element()) {
        let tag = node.tag_name().name();
        // Elements allowed once: keep the first.
        if let Some((_, single)) = SINGLE.iter().find(|(parent, _)| *parent == tag) {
            let mut seen = HashSet::new();
            for child in node.children().filter(|c| c.is_element()) {
                let child_tag = child.tag_name().name();
                if single.contains(&child_tag) && !seen.insert(child_tag) {
                    let owner = match node.parent_element() {
                        Some(p) if tag != "joint" => format!("{} {:?} {tag}", p.tag_name().name(), name_of(p)),
                        _ => format!("{tag} {:?}", name_of(node)),
                    };
                    warnings.push(format!(
                        "{owner}: a second <{child_tag}> is ignored (the first is used, as urdfdom does)"
                    ));
                    edits.push(Edit::Delete(child.range()));
                }
            }
        }
        // <limit> without effort or velocity.
        if tag == "limit" && node.parent_element().is_some_and(|p| p.tag_name().name() == "joint") {
            let joint = node.parent_element().map(name_of).unwrap_or_default();
            let mut insert = String::new();
            for attr in ["effort", "velocity"] {
                if node.attribute(attr).is_none() {
                    warnings.push(format!("joint {joint:?}: <limit> has no {attr}; {attr} = 0 is assumed"));
                    insert.push_str(&format!(" {attr}=\"0\""));
                }
            }
            if !insert.is_empty() {
                // After the last attribute, or after the tag name.
                let at = node.attributes().map(|a| a.range().end).max().unwrap_or(node.range().start + "<limit".len());
                edits.push(Edit::Insert(at, insert));
            }
        }
    }

    // Parents never defined as links.
    let links: HashSet<&str> =
        robot.children().filter(|c| c.has_tag_name("link")).filter_map(|l| l.attribute("name")).collect();
    let mut missing: Vec<&str> = Vec::new();
    for joint in robot.children().filter(|c| c.has_tag_name("joint")) {
        if let Some(parent) = joint.children().find(|c| c.has_tag_name("parent")).and_then(|p| p.attribute("link"))
            && !links.contains(parent)
            && !missing.contains(&parent)
        {
            missing.push(parent);
        }
    }
    // Repaired only where the added link becomes the tree's one root (as `world`
    // above the hand's base link); otherwise the model's own check names the joint.
    let children: HashSet<&str> = robot
        .children()
        .filter(|c| c.has_tag_name("joint"))
        .filter_map(|j| j.children().find(|c| c.has_tag_name("child")).and_then(|c| c.attribute("link")))
        .collect();
    let one_root = missing.len() == 1 && links.iter().all(|l| children.contains(l));
    if one_root {
        // Before the closing tag of <robot>.
        let end = robot.range().end;
        let at = text[..end].rfind("</").unwrap_or(end);
        for name in &missing {
            warnings.push(format!(
                "link {name:?} is a joint's parent but is not defined; an empty link is assumed (add <link name={name:?}/>)"
            ));
        }
        let links: String = missing.iter().map(|n| format!("<link name=\"{n}\"/>")).collect();
        edits.push(Edit::Insert(at, links));
    }

    // Edits inside a deleted element go with it; the rest apply from the end,
    // so that earlier offsets stay valid.
    let deleted: Vec<std::ops::Range<usize>> =
        edits.iter().filter_map(|e| if let Edit::Delete(r) = e { Some(r.clone()) } else { None }).collect();
    let inside = |at: usize, own: Option<&std::ops::Range<usize>>| {
        deleted.iter().any(|r| Some(r) != own && r.start <= at && at < r.end)
    };
    edits.retain(|e| match e {
        Edit::Insert(at, _) => !inside(*at, None),
        Edit::Delete(r) => !inside(r.start, Some(r)),
    });
    edits.sort_by_key(|e| std::cmp::Reverse(e.at()));
    let mut out = text.to_string();
    for edit in edits {
        match edit {
            Edit::Insert(at, s) => out.insert_str(at, &s),
            Edit::Delete(r) => out.replace_range(r, ""),
        }
    }
    (out, warnings)
}

#[cfg(test)]
mod tests {
    use super::normalise;

    #[test]
    fn files_ros_reads_are_repaired_with_a_warning_each() {
        let text = r#"<robot name="r">
  <link name="a"><visual><material name="m"/><material name="n"/><geometry><box size="1 1 1"/></geometry></visual></link>
  <link name="b"/>
  <joint name="j" type="revolute"><parent link="a"/><child link="b"/><limit lower="0" upper="1"/></joint>
  <joint name="w" type="fixed"><parent link="world"/><child link="a"/></joint>
</robot>"#;
        let (fixed, warnings) = normalise(text);
        assert_eq!(warnings.len(), 4, "{warnings:#?}");
        assert!(fixed.contains(r#"<limit lower="0" upper="1" effort="0" velocity="0"/>"#), "{fixed}");
        assert!(fixed.contains(r#"<material name="m"/><geometry>"#) && !fixed.contains(r#"name="n""#), "{fixed}");
        assert!(fixed.contains(r#"<link name="world"/></robot>"#), "{fixed}");
        assert!(warnings[0].contains("link \"a\" visual: a second <material>"), "{warnings:#?}");
        // A file that needs nothing is untouched; text that is not XML is left for urdf-rs to report.
        let clean = r#"<robot name="r"><link name="a"/></robot>"#;
        assert_eq!(normalise(clean), (clean.to_string(), Vec::new()));
        assert_eq!(normalise("<robot").0, "<robot");
    }
}
