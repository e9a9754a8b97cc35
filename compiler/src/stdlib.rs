//! The standard library, embedded into the binary so that `import std.NAME;` works from
//! anywhere, whatever the current directory.

/// (name as imported after `std.`, file text)
pub const LIBRARIES: &[(&str, &str)] = &[("robots", include_str!("../../stdlib/robots.cell"))];

pub fn get(name: &str) -> Option<&'static str> {
    LIBRARIES.iter().find(|(n, _)| *n == name).map(|(_, t)| *t)
}
