" Vim syntax file
" Language:    cell (multi-robot production cells, compiled by cellc)
" Filenames:   *.cell

if exists('b:current_syntax')
  finish
endif

let s:cpo_save = &cpo
set cpo&vim

syn case match

" Comments and strings ------------------------------------------------------
syn keyword cellTodo       contained TODO FIXME XXX NOTE
syn match   cellLineComment "//.*$" contains=cellTodo,@Spell
syn region  cellBlockComment start="/\*" end="\*/" contains=cellTodo,@Spell
syn match   cellEscape     contained +\\["\\]+
syn match   cellBadEscape  contained +\\[^"\\]+
syn region  cellString     start=+"+ skip=+\\\\\|\\"+ end=+"+ end=+$+ oneline contains=cellEscape,cellBadEscape

" Keywords --------------------------------------------------------------------
syn keyword cellImport     import
" `property` is not a keyword here: it opens the cellProperty region below.
syn keyword cellDecl       cell kind robot task obstacle conflict move
syn keyword cellAt         at
syn keyword cellBoolean    true false
syn match   cellHome       "\<home\>"

" The letters of the property language are reserved everywhere; outside a
" property they can only be a mistake (for instance `robot R`).
syn match   cellReservedLetter "\<[PRFGUX]\>"

" Fields of the cell, kinds, robots, tasks and obstacles.
syn match   cellField      "\<\%(tick\|clearance\|base\|home\|reach_radius\|reach\|speed\|arm_radius\|shoulder\|move_time\|duration\|interrupt\|repair\|pos\|after\|center\|size\)\>\ze\s*=[=?]\@!"

" Declared names (the word after the declaring keyword) -------------------
syn match   cellCellName     "\%(\<cell\s\+\)\@<=\%(\<[PRFGUX]\>\)\@!\h\w*"
syn match   cellKindName     "\%(\<kind\s\+\)\@<=\%(\<[PRFGUX]\>\)\@!\h\w*"
syn match   cellRobotName    "\%(\<robot\s\+\)\@<=\%(\<[PRFGUX]\>\)\@!\h\w*"
syn match   cellTaskName     "\%(\<task\s\+\)\@<=\%(\<[PRFGUX]\>\)\@!\h\w*"
syn match   cellObstacleName "\%(\<obstacle\s\+\)\@<=\%(\<[PRFGUX]\>\)\@!\h\w*"
syn match   cellPropertyName "\%(\<property\s\+\)\@<=\%(\<[PRFGUX]\>\)\@!\h\w*"
syn match   cellMoveRobot    "\%(\<move\s\+\)\@<=\%(\<[PRFGUX]\>\)\@!\h\w*"
syn match   cellInherit      "\%(\<robot\s\+\h\w*\s*:\s*\)\@<=\%(\<[PRFGUX]\>\)\@!\h\w*"
" ROBOT.TASK in a conflict
syn match   cellQualified    "\<\h\w*\.\h\w*\>" contains=cellQualDot
syn match   cellQualDot      contained "\."
" After cellQualified, so that `import std.robots` is a path, not ROBOT.TASK.
syn match   cellImportPath   "\%(\<import\s\+\)\@<=\h\w*\%(\.\h\w*\)*"

" Numbers and units ------------------------------------------------------------
syn match   cellUnit       contained "\%(mm/s\|cm/s\|m/s\|ms\|min\|mm\|cm\|m\|s\|h\)\>\|%"
syn match   cellNumber     "\<\d\+\%(\.\d\+\)\=\%([eE][+-]\=\d\+\)\=\>\%(\s*\%(\%(mm/s\|cm/s\|m/s\|ms\|min\|mm\|cm\|m\|s\|h\)\>\|%\)\)\=" contains=cellUnit
" The unit after a vector `(x, y, z) m`
syn match   cellVectorUnit ")\@<=\s*\%(\%(mm\|cm\|m\)\>\|\%(mm/s\|cm/s\|m/s\|ms\|min\|s\|h\)\>\|%\)" contains=cellUnit

" Operators -------------------------------------------------------------------
syn match   cellOperator   "=?\|>=\|<=\|[<>!&|]"
" After cellOperator, so that `<->` is one arrow and not `<` then `->`.
syn match   cellArrow      "<->\|->"

" Properties: the query language ---------------------------------------------
syn region  cellProperty   matchgroup=cellDecl start="\<property\>" end="\ze;" keepend transparent
      \ contains=cellPropertyName,cellArrow,cellQuantifier,cellTemporal,cellAtom,cellPredicate,cellBoolean,cellHome,cellNumber,cellOperator,cellLineComment,cellBlockComment
syn match   cellQuantifier contained "\<[PR]\>"
syn match   cellTemporal   contained "\<[FGUX]\>"
syn keyword cellAtom       contained cycle_completed collision
syn match   cellPredicate  contained "\<\%(done\|interrupted\|idle\|busy\|at\)\ze\s*("

" Links ------------------------------------------------------------------------
hi def link cellTodo           Todo
hi def link cellLineComment    Comment
hi def link cellBlockComment   Comment
hi def link cellString         String
hi def link cellEscape         SpecialChar
hi def link cellBadEscape      Error
hi def link cellImport         Include
hi def link cellImportPath     String
hi def link cellDecl           Keyword
hi def link cellAt             Keyword
hi def link cellBoolean        Boolean
hi def link cellHome           Constant
hi def link cellReservedLetter Error
hi def link cellField          Identifier
hi def link cellCellName       Structure
hi def link cellKindName       Type
hi def link cellRobotName      Function
hi def link cellTaskName       Function
hi def link cellObstacleName   Type
hi def link cellPropertyName   Function
hi def link cellMoveRobot      Identifier
hi def link cellInherit        Type
hi def link cellQualified      Identifier
hi def link cellQualDot        Delimiter
hi def link cellNumber         Number
hi def link cellUnit           Special
hi def link cellVectorUnit     Special
hi def link cellArrow          Operator
hi def link cellOperator       Operator
hi def link cellQuantifier     Statement
hi def link cellTemporal       Statement
hi def link cellAtom           Constant
hi def link cellPredicate      Function

let b:current_syntax = 'cell'

let &cpo = s:cpo_save
unlet s:cpo_save
