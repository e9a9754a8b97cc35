//! One function per request: parse the parameters, ask `cellc::ide`, convert the answer.

use lsp_server::{ErrorCode, Request};
use lsp_types::request::{self as req, Request as _};
use lsp_types::{
    CodeAction, CodeActionKind, CodeActionOrCommand, CodeActionParams, CompletionItem,
    CompletionItemKind, CompletionParams, CompletionResponse, DocumentFormattingParams,
    DocumentSymbol, DocumentSymbolParams, DocumentSymbolResponse, GotoDefinitionParams,
    GotoDefinitionResponse, Hover, HoverContents, HoverParams, InlayHint, InlayHintKind,
    InlayHintLabel, InlayHintParams, InlayHintTooltip, InsertTextFormat, Location, MarkupContent,
    MarkupKind, Position, PrepareRenameResponse, Range, ReferenceParams, RenameParams, SymbolKind,
    TextDocumentPositionParams, TextEdit, Url, WorkspaceEdit,
};
use serde::de::DeserializeOwned;
use serde_json::Value;

use super::convert;
use super::doc::{Doc, Docs};
use cellc::ide::{self, CompletionKind, SymKind};

type Answer = Result<Value, (ErrorCode, String)>;

fn params<P: DeserializeOwned>(req: Request) -> Result<P, (ErrorCode, String)> {
    serde_json::from_value(req.params)
        .map_err(|e| (ErrorCode::InvalidParams, format!("invalid parameters: {e}")))
}

fn json<T: serde::Serialize>(v: T) -> Answer {
    serde_json::to_value(v).map_err(|e| (ErrorCode::InternalError, e.to_string()))
}

fn unknown(uri: &Url) -> (ErrorCode, String) {
    (
        ErrorCode::InvalidParams,
        format!("{uri} is not open (send textDocument/didOpen first)"),
    )
}

/// Answer one request (`shutdown` is handled by the connection).
pub fn request(s: &mut Docs, r: Request) -> Answer {
    match r.method.as_str() {
        req::HoverRequest::METHOD => hover(s, params(r)?),
        req::GotoDefinition::METHOD => definition(s, params(r)?),
        req::References::METHOD => references(s, params(r)?),
        req::PrepareRenameRequest::METHOD => prepare_rename(s, params(r)?),
        req::Rename::METHOD => rename(s, params(r)?),
        req::Completion::METHOD => completion(s, params(r)?),
        req::DocumentSymbolRequest::METHOD => symbols(s, params(r)?),
        req::Formatting::METHOD => formatting(s, params(r)?),
        req::CodeActionRequest::METHOD => code_actions(s, params(r)?),
        req::InlayHintRequest::METHOD => inlay_hints(s, params(r)?),
        m => Err((
            ErrorCode::MethodNotFound,
            format!("cellc lsp does not answer {m}"),
        )),
    }
}

/// The document and the byte offset of a position in it.
fn at<'s>(
    s: &'s mut Docs,
    p: &TextDocumentPositionParams,
) -> Result<(&'s mut Doc, usize), (ErrorCode, String)> {
    let doc = s
        .get_mut(&p.text_document.uri)
        .ok_or_else(|| unknown(&p.text_document.uri))?;
    let offset = convert::offset(doc.analysis(), p.position);
    Ok((doc, offset))
}

fn hover(s: &mut Docs, p: HoverParams) -> Answer {
    let (doc, offset) = at(s, &p.text_document_position_params)?;
    let stale = doc.last_good.clone();
    let a = doc.analysis();
    let Some((span, text)) = ide::hover(a, stale.as_ref(), offset) else {
        return Ok(Value::Null);
    };
    json(Hover {
        contents: HoverContents::Markup(MarkupContent {
            kind: MarkupKind::Markdown,
            value: text,
        }),
        range: Some(convert::range(a, span)),
    })
}

fn definition(s: &mut Docs, p: GotoDefinitionParams) -> Answer {
    let uri = p.text_document_position_params.text_document.uri.clone();
    let (doc, offset) = at(s, &p.text_document_position_params)?;
    let a = doc.analysis();
    match a
        .definition(offset)
        .and_then(|span| convert::location(a, &uri, span))
    {
        Some(l) => json(GotoDefinitionResponse::Scalar(l)),
        None => Ok(Value::Null),
    }
}

fn references(s: &mut Docs, p: ReferenceParams) -> Answer {
    let uri = p.text_document_position.text_document.uri.clone();
    let (doc, offset) = at(s, &p.text_document_position)?;
    let a = doc.analysis();
    let locs: Vec<Location> = a
        .references(offset, p.context.include_declaration)
        .into_iter()
        .filter_map(|span| convert::location(a, &uri, span))
        .collect();
    json(locs)
}

fn prepare_rename(s: &mut Docs, p: TextDocumentPositionParams) -> Answer {
    let (doc, offset) = at(s, &p)?;
    let a = doc.analysis();
    match a.symbol_at(offset) {
        Some((i, span))
            if a.symbols[i].kind != SymKind::File && a.symbols[i].def.file == a.main =>
        {
            json(PrepareRenameResponse::Range(convert::range(a, span)))
        }
        Some((i, _)) => Err((
            ErrorCode::RequestFailed,
            format!("`{}` cannot be renamed from this file", a.symbols[i].name),
        )),
        None => Ok(Value::Null),
    }
}

fn rename(s: &mut Docs, p: RenameParams) -> Answer {
    let uri = p.text_document_position.text_document.uri.clone();
    let (doc, offset) = at(s, &p.text_document_position)?;
    let a = doc.analysis();
    let edits = ide::rename(a, offset, &p.new_name).map_err(|e| (ErrorCode::RequestFailed, e))?;
    let edits: Vec<TextEdit> = edits
        .into_iter()
        .map(|(span, text)| TextEdit::new(convert::range(a, span), text))
        .collect();
    json(WorkspaceEdit {
        changes: Some([(uri, edits)].into_iter().collect()),
        ..Default::default()
    })
}

fn completion(s: &mut Docs, p: CompletionParams) -> Answer {
    let (doc, offset) = at(s, &p.text_document_position)?;
    let items: Vec<CompletionItem> = ide::completions(doc.analysis(), offset)
        .into_iter()
        .map(|c| CompletionItem {
            kind: Some(match c.kind {
                CompletionKind::Field => CompletionItemKind::FIELD,
                CompletionKind::Keyword => CompletionItemKind::KEYWORD,
                CompletionKind::Unit => CompletionItemKind::UNIT,
                CompletionKind::Module => CompletionItemKind::MODULE,
                CompletionKind::Atom => CompletionItemKind::FUNCTION,
                CompletionKind::Name(k) => symbol_kind_completion(k),
            }),
            detail: Some(c.detail),
            insert_text_format: c.snippet.as_ref().map(|_| InsertTextFormat::SNIPPET),
            insert_text: c.snippet,
            label: c.label,
            ..Default::default()
        })
        .collect();
    json(CompletionResponse::Array(items))
}

fn symbol_kind_completion(k: SymKind) -> CompletionItemKind {
    match k {
        SymKind::Robot => CompletionItemKind::CLASS,
        SymKind::Task => CompletionItemKind::EVENT,
        SymKind::Kind => CompletionItemKind::INTERFACE,
        SymKind::Obstacle => CompletionItemKind::STRUCT,
        SymKind::Property => CompletionItemKind::PROPERTY,
        SymKind::Cell => CompletionItemKind::MODULE,
        SymKind::File => CompletionItemKind::FILE,
    }
}

fn symbol_kind(k: SymKind) -> SymbolKind {
    match k {
        SymKind::Cell => SymbolKind::MODULE,
        SymKind::Robot => SymbolKind::CLASS,
        SymKind::Task => SymbolKind::EVENT,
        SymKind::Kind => SymbolKind::INTERFACE,
        SymKind::Obstacle => SymbolKind::STRUCT,
        SymKind::Property => SymbolKind::PROPERTY,
        SymKind::File => SymbolKind::FILE,
    }
}

fn symbols(s: &mut Docs, p: DocumentSymbolParams) -> Answer {
    let doc = s
        .get_mut(&p.text_document.uri)
        .ok_or_else(|| unknown(&p.text_document.uri))?;
    let a = doc.analysis();
    #[allow(deprecated)]
    let sym = |x: &ide::Symbol, children: Option<Vec<DocumentSymbol>>| DocumentSymbol {
        name: x.name.clone(),
        detail: Some(x.kind.noun().into()),
        kind: symbol_kind(x.kind),
        tags: None,
        deprecated: None,
        range: convert::range(a, x.decl),
        selection_range: convert::range(a, x.def),
        children,
    };
    let out: Vec<DocumentSymbol> = a
        .outline()
        .into_iter()
        .map(|(parent, kids)| {
            let children: Vec<DocumentSymbol> = kids.into_iter().map(|k| sym(k, None)).collect();
            sym(parent, (!children.is_empty()).then_some(children))
        })
        .collect();
    json(DocumentSymbolResponse::Nested(out))
}

fn formatting(s: &mut Docs, p: DocumentFormattingParams) -> Answer {
    let doc = s
        .get_mut(&p.text_document.uri)
        .ok_or_else(|| unknown(&p.text_document.uri))?;
    match cellc::format::format(cellc::source::FileId(0), &doc.text) {
        Ok(out) if out == doc.text => json(Vec::<TextEdit>::new()),
        Ok(out) => {
            let idx = ide::LineIndex::new(&doc.text);
            let (l, c) = idx.position(&doc.text, doc.text.len());
            json(vec![TextEdit::new(
                Range::new(Position::new(0, 0), Position::new(l, c)),
                out,
            )])
        }
        // A file with syntax errors is left alone (its diagnostics say why).
        Err(cellc::format::FormatError::Syntax(_)) => Ok(Value::Null),
        Err(cellc::format::FormatError::Internal(m)) => Err((ErrorCode::InternalError, m)),
    }
}

fn code_actions(s: &mut Docs, p: CodeActionParams) -> Answer {
    let uri = p.text_document.uri.clone();
    let doc = s.get_mut(&uri).ok_or_else(|| unknown(&uri))?;
    let a = doc.analysis();
    let mut out = Vec::new();
    for d in &a.diagnostics {
        let Some(primary) = &d.primary else { continue };
        if primary.span.file != a.main {
            continue;
        }
        let r = convert::range(a, primary.span);
        // Only the diagnostics that touch the asked range.
        if r.end < p.range.start || p.range.end < r.start {
            continue;
        }
        let diag = convert::diagnostic(a, &uri, d);
        for fix in ide::fixes(a, d) {
            let edits: Vec<TextEdit> = fix
                .edits
                .iter()
                .filter(|(span, _)| span.file == a.main)
                .map(|(span, text)| TextEdit::new(convert::range(a, *span), text.clone()))
                .collect();
            out.push(CodeActionOrCommand::CodeAction(CodeAction {
                title: fix.title,
                kind: Some(CodeActionKind::QUICKFIX),
                diagnostics: Some(vec![diag.clone()]),
                edit: Some(WorkspaceEdit {
                    changes: Some([(uri.clone(), edits)].into_iter().collect()),
                    ..Default::default()
                }),
                is_preferred: Some(true),
                ..Default::default()
            }));
        }
    }
    json(out)
}

fn inlay_hints(s: &mut Docs, p: InlayHintParams) -> Answer {
    let doc = s
        .get_mut(&p.text_document.uri)
        .ok_or_else(|| unknown(&p.text_document.uri))?;
    let stale = doc.last_good.clone();
    let a = doc.analysis();
    let cell = a.cell.as_ref().or(stale.as_ref());
    let text = a.text();
    let idx = ide::LineIndex::new(text);
    let hints: Vec<InlayHint> = ide::inlay_hints(a, cell)
        .into_iter()
        .filter_map(|h| {
            let (l, c) = idx.position(text, h.offset);
            let pos = Position::new(l, c);
            (p.range.start <= pos && pos <= p.range.end).then_some(InlayHint {
                position: pos,
                label: InlayHintLabel::String(h.label),
                kind: Some(InlayHintKind::TYPE),
                text_edits: None,
                tooltip: Some(InlayHintTooltip::String(h.tooltip)),
                padding_left: Some(true),
                padding_right: Some(false),
                data: None,
            })
        })
        .collect();
    json(hints)
}
