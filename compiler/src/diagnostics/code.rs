//! The stable diagnostic codes and their severities. A code, once given a meaning,
//! keeps it: new problems get new codes.

use serde::Serialize;

/// The stable diagnostic codes. `E…` are errors, `W…` warnings. A code, once given a
/// meaning, keeps it: new problems get new codes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Code {
    // Lexical and syntax errors.
    E0001,
    E0002,
    E0003,
    E0004,
    E0005,
    E0006,
    // Names.
    E0101,
    E0102,
    E0103,
    E0104,
    E0105,
    E0106,
    E0107,
    E0108,
    E0109,
    E0110,
    E0111,
    E0112,
    // Values.
    E0201,
    E0202,
    E0203,
    E0204,
    E0205,
    E0206,
    // Robots, tasks, dependencies, moves.
    E0301,
    W0302,
    E0303,
    E0304,
    E0305,
    E0306,
    E0307,
    E0308,
    E0309,
    E0310,
    // Imports.
    E0401,
    E0402,
    E0403,
    E0404,
    E0405,
    // Geometry (reserved for the geometry stage).
    E0501,
    E0502,
    E0503,
    W0504,
    W0505,
    E0506,
    E0507,
    E0508,
    E0509,
    // Other warnings.
    W0601,
    W0602,
    W0603,
    W0604,
    // Lowering.
    E0701,
    W0702,
    W0703,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Severity {
    Error,
    Warning,
}

impl Code {
    pub const ALL: &'static [Code] = &[
        Code::E0001,
        Code::E0002,
        Code::E0003,
        Code::E0004,
        Code::E0005,
        Code::E0006,
        Code::E0101,
        Code::E0102,
        Code::E0103,
        Code::E0104,
        Code::E0105,
        Code::E0106,
        Code::E0107,
        Code::E0108,
        Code::E0109,
        Code::E0110,
        Code::E0111,
        Code::E0112,
        Code::E0201,
        Code::E0202,
        Code::E0203,
        Code::E0204,
        Code::E0205,
        Code::E0206,
        Code::E0301,
        Code::W0302,
        Code::E0303,
        Code::E0304,
        Code::E0305,
        Code::E0306,
        Code::E0307,
        Code::E0308,
        Code::E0309,
        Code::E0310,
        Code::E0401,
        Code::E0402,
        Code::E0403,
        Code::E0404,
        Code::E0405,
        Code::E0501,
        Code::E0502,
        Code::E0503,
        Code::W0504,
        Code::W0505,
        Code::E0506,
        Code::E0507,
        Code::E0508,
        Code::E0509,
        Code::W0601,
        Code::W0602,
        Code::W0603,
        Code::W0604,
        Code::E0701,
        Code::W0702,
        Code::W0703,
    ];

    pub fn as_str(self) -> String {
        format!("{self:?}")
    }

    pub fn parse(s: &str) -> Option<Code> {
        let s = s.trim().to_ascii_uppercase();
        Code::ALL.iter().copied().find(|c| c.as_str() == s)
    }

    pub fn severity(self) -> Severity {
        if format!("{self:?}").starts_with('W') {
            Severity::Warning
        } else {
            Severity::Error
        }
    }

    /// Codes kept for checks of a later stage that does not report them yet.
    pub fn is_reserved(self) -> bool {
        matches!(self, Code::E0104)
    }
}
