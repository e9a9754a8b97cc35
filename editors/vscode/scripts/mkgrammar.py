"""Generate ../syntaxes/cell.tmLanguage.json. Run from editors/vscode: python3 scripts/mkgrammar.py syntaxes/cell.tmLanguage.json"""
import json, sys

ID = r"[A-Za-z_][A-Za-z0-9_]*"
RESERVED = "import|cell|kind|robot|task|obstacle|conflict|move|property|at|true|false|P|R|F|G|U|X"
NAME = r"(?!(?:%s)\b)%s" % (RESERVED, ID)          # a declared name (never a reserved word)
UNIT = r"(?:(mm/s|cm/s|m/s|ms|min|mm|cm|m|s|h)\b|(%))"
FIELDS = "tick|clearance|base|home|reach_radius|reach|speed|arm_radius|shoulder|move_time|duration|interrupt|repair|pos|after|center|size"

def number():
    return {
        "name": "meta.quantity.cell",
        "match": r"(-)?\b([0-9]+(?:\.[0-9]+)?(?:[eE][+-]?[0-9]+)?)\b(?:\s*" + UNIT + r")?",
        "captures": {
            "1": {"name": "constant.numeric.sign.cell"},
            "2": {"name": "constant.numeric.cell"},
            "3": {"name": "keyword.other.unit.cell"},
            "4": {"name": "keyword.other.unit.cell"},
        },
    }

g = {
    "$schema": "https://raw.githubusercontent.com/martinring/tmlanguage/master/tmlanguage.json",
    "name": "Cell",
    "scopeName": "source.cell",
    "fileTypes": ["cell"],
    "patterns": [
        {"include": "#comments"},
        {"include": "#strings"},
        {"include": "#import"},
        {"include": "#property"},
        {"include": "#declarations"},
        {"include": "#conflict"},
        {"include": "#move"},
        {"include": "#field"},
        {"include": "#values"},
        {"include": "#keywords"},
        {"include": "#reserved-letters"},
        {"include": "#punctuation"},
    ],
    "repository": {
        "comments": {
            "patterns": [
                {
                    "name": "comment.block.cell",
                    "begin": r"/\*",
                    "end": r"\*/",
                    "beginCaptures": {"0": {"name": "punctuation.definition.comment.begin.cell"}},
                    "endCaptures": {"0": {"name": "punctuation.definition.comment.end.cell"}},
                },
                {
                    "name": "comment.line.double-slash.cell",
                    "begin": r"//",
                    "end": r"$",
                    "beginCaptures": {"0": {"name": "punctuation.definition.comment.cell"}},
                },
            ]
        },
        "strings": {
            "name": "string.quoted.double.cell",
            "begin": '"',
            "end": r'"|$',
            "beginCaptures": {"0": {"name": "punctuation.definition.string.begin.cell"}},
            "endCaptures": {"0": {"name": "punctuation.definition.string.end.cell"}},
            "patterns": [
                {"name": "constant.character.escape.cell", "match": r'\\["\\]'},
                {"name": "invalid.illegal.escape.cell", "match": r"\\."},
            ],
        },
        "import": {
            "name": "meta.import.cell",
            "begin": r"\b(import)\b",
            "end": r";",
            "beginCaptures": {"1": {"name": "keyword.control.import.cell"}},
            "endCaptures": {"0": {"name": "punctuation.terminator.cell"}},
            "patterns": [
                {"include": "#comments"},
                {"include": "#strings"},
                {"name": "support.type.std.cell", "match": r"\bstd\b"},
                {"name": "entity.name.namespace.cell", "match": ID},
                {"name": "punctuation.separator.dot.cell", "match": r"\."},
            ],
        },
        "declarations": {
            "patterns": [
                {
                    "match": r"\b(cell)\s+(" + NAME + r")",
                    "captures": {
                        "1": {"name": "storage.type.cell.cell"},
                        "2": {"name": "entity.name.namespace.cell"},
                    },
                },
                {
                    "match": r"\b(kind)\s+(" + NAME + r")",
                    "captures": {
                        "1": {"name": "storage.type.kind.cell"},
                        "2": {"name": "entity.name.type.kind.cell"},
                    },
                },
                {
                    "match": r"\b(robot)\s+(" + NAME + r")(?:\s*(:)\s*(" + NAME + r"))?",
                    "captures": {
                        "1": {"name": "storage.type.robot.cell"},
                        "2": {"name": "entity.name.class.robot.cell"},
                        "3": {"name": "punctuation.separator.kind.cell"},
                        "4": {"name": "entity.other.inherited-class.kind.cell"},
                    },
                },
                {
                    "match": r"\b(task)\s+(" + NAME + r")(?:\s+(at)\b)?",
                    "captures": {
                        "1": {"name": "storage.type.task.cell"},
                        "2": {"name": "entity.name.function.task.cell"},
                        "3": {"name": "keyword.other.at.cell"},
                    },
                },
                {
                    "match": r"\b(obstacle)\s+(" + NAME + r")",
                    "captures": {
                        "1": {"name": "storage.type.obstacle.cell"},
                        "2": {"name": "entity.name.type.obstacle.cell"},
                    },
                },
            ]
        },
        "conflict": {
            "name": "meta.conflict.cell",
            "begin": r"\b(conflict)\b",
            "end": r";",
            "beginCaptures": {"1": {"name": "storage.type.conflict.cell"}},
            "endCaptures": {"0": {"name": "punctuation.terminator.cell"}},
            "patterns": [
                {"include": "#comments"},
                {
                    "match": r"(" + ID + r")\s*(\.)\s*(" + ID + r")",
                    "captures": {
                        "1": {"name": "variable.other.robot.cell"},
                        "2": {"name": "punctuation.accessor.cell"},
                        "3": {"name": "variable.other.task.cell"},
                    },
                },
                {"name": "keyword.operator.arrow.cell", "match": r"<->"},
            ],
        },
        "move": {
            "name": "meta.move.cell",
            "begin": r"\b(move)\s+(" + NAME + r")?",
            "end": r";",
            "beginCaptures": {
                "1": {"name": "storage.type.move.cell"},
                "2": {"name": "variable.other.robot.cell"},
            },
            "endCaptures": {"0": {"name": "punctuation.terminator.cell"}},
            "patterns": [
                {"include": "#comments"},
                {"name": "keyword.operator.arrow.cell", "match": r"<->|->"},
                {"name": "keyword.operator.assignment.cell", "match": r"="},
                {"include": "#values"},
                {"name": "variable.other.task.cell", "match": ID},
            ],
        },
        "field": {
            "match": r"\b(?:(" + FIELDS + r")|(" + NAME + r"))\s*(=)(?![=?])",
            "captures": {
                "1": {"name": "support.type.property-name.cell"},
                "2": {"name": "variable.other.field.cell"},
                "3": {"name": "keyword.operator.assignment.cell"},
            },
        },
        "values": {
            "patterns": [
                {"include": "#comments"},
                {
                    "comment": "the unit after a vector (x, y, z) applies to all three coordinates",
                    "match": r"(?<=\))\s*" + UNIT,
                    "captures": {
                        "1": {"name": "keyword.other.unit.cell"},
                        "2": {"name": "keyword.other.unit.cell"},
                    },
                },
                {"name": "keyword.operator.arrow.cell", "match": r"<->|->"},
                number(),
                {"name": "constant.language.boolean.cell", "match": r"\b(?:true|false)\b"},
                {"name": "variable.language.home.cell", "match": r"\bhome\b"},
            ]
        },
        "keywords": {
            "patterns": [
                {"name": "keyword.control.import.cell", "match": r"\bimport\b"},
                {"name": "storage.type.cell", "match": r"\b(?:cell|kind|robot|task|obstacle|conflict|move|property)\b"},
                {"name": "keyword.other.at.cell", "match": r"\bat\b"},
            ]
        },
        "reserved-letters": {
            "comment": "P R F G U X belong to the property language and may not be used as names",
            "name": "invalid.illegal.reserved.cell",
            "match": r"\b[PRFGUX]\b",
        },
        "property": {
            "name": "meta.property.cell",
            "begin": r"\b(property)\s+(" + NAME + r")?\s*(=)?",
            "end": r";",
            "beginCaptures": {
                "1": {"name": "storage.type.property.cell"},
                "2": {"name": "entity.name.function.property.cell"},
                "3": {"name": "keyword.operator.assignment.cell"},
            },
            "endCaptures": {"0": {"name": "punctuation.terminator.cell"}},
            "patterns": [
                {"include": "#comments"},
                {
                    "comment": "P and R open a query",
                    "name": "keyword.operator.quantifier.cell",
                    "match": r"\b[PR]\b",
                },
                {
                    "comment": "F (eventually), G (globally), U (until), X (next)",
                    "name": "keyword.operator.temporal.cell",
                    "match": r"\b[FGUX]\b",
                },
                {"name": "keyword.operator.query.cell", "match": r"=\?"},
                {"name": "keyword.operator.comparison.cell", "match": r">=|<=|>|<"},
                {"name": "keyword.operator.logical.cell", "match": r"!|&|\|"},
                {
                    "name": "support.constant.atom.cell",
                    "match": r"\b(?:cycle_completed|collision)\b",
                },
                {
                    "match": r"\b(done|interrupted|idle|busy|at)\s*(\()",
                    "captures": {
                        "1": {"name": "support.function.predicate.cell"},
                        "2": {"name": "punctuation.section.parens.begin.cell"},
                    },
                },
                {"name": "constant.language.boolean.cell", "match": r"\b(?:true|false)\b"},
                {"name": "variable.language.home.cell", "match": r"\bhome\b"},
                number(),
                {"name": "punctuation.section.brackets.cell", "match": r"[\[\]]"},
                {"name": "punctuation.section.parens.cell", "match": r"[()]"},
                {"name": "punctuation.separator.comma.cell", "match": r","},
                {"name": "variable.other.name.cell", "match": ID},
            ],
        },
        "punctuation": {
            "patterns": [
                {"name": "keyword.operator.arrow.cell", "match": r"<->|->"},
                {"name": "keyword.operator.assignment.cell", "match": r"="},
                {"name": "punctuation.terminator.cell", "match": r";"},
                {"name": "punctuation.separator.comma.cell", "match": r","},
                {"name": "punctuation.separator.kind.cell", "match": r":"},
                {"name": "punctuation.accessor.cell", "match": r"\."},
                {"name": "punctuation.section.braces.cell", "match": r"[{}]"},
                {"name": "punctuation.section.parens.cell", "match": r"[()]"},
            ]
        },
    },
}
json.dump(g, open(sys.argv[1], "w"), indent=2)
open(sys.argv[1], "a").write("\n")
