//! pest parser (grammar in `grammar/expr.pest`) and AST construction with limits.

use super::ast::{BinOp, Expr, ExprKind, Span};
use super::error::ExprError;
use super::{MAX_DEPTH, MAX_LEN};
use pest::iterators::Pair;
use pest::Parser;

#[derive(pest_derive::Parser)]
#[grammar = "../grammar/expr.pest"]
struct ExprParser;

/// The human name of every grammar rule, used in syntax errors. One exhaustive match
/// (adding a rule without a name does not compile).
fn rule_name(r: Rule) -> &'static str {
    match r {
        Rule::EOI => "end of input",
        Rule::WHITESPACE => "whitespace",
        Rule::expression => "an expression",
        Rule::conj => "an expression",
        Rule::cmp => "an expression",
        Rule::sum => "an expression",
        Rule::product => "an expression",
        Rule::unary => "an expression",
        Rule::postfix => "an expression",
        Rule::primary => "an expression",
        Rule::call => "a function call",
        Rule::args => "a function argument",
        Rule::paren => "`(`",
        Rule::member => "`.member`",
        Rule::lparen => "`(`",
        Rule::rparen => "`)`",
        Rule::comma => "`,`",
        Rule::dot => "`.`",
        Rule::and_op => "`&&`",
        Rule::eq_op => "`==`",
        Rule::add_op => "`+` or `-`",
        Rule::mul_op => "`*` or `/`",
        Rule::neg => "`-`",
        Rule::ident => "an identifier",
        Rule::number => "a number",
    }
}

/// Check the length limit and the bracket depth before parsing, so that the recursive
/// descent parser can never exhaust the stack.
fn precheck(src: &str) -> Result<(), ExprError> {
    if src.len() > MAX_LEN {
        let mut start = MAX_LEN;
        while !src.is_char_boundary(start) {
            start -= 1;
        }
        return Err(ExprError::TooLong {
            span: Span::new(start, src.len()),
            len: src.len(),
            max: MAX_LEN,
        });
    }
    let mut depth = 0usize;
    for (i, c) in src.char_indices() {
        match c {
            '(' | '[' | '{' => {
                depth += 1;
                if depth > MAX_DEPTH {
                    return Err(ExprError::TooDeep {
                        span: Span::new(i, i + 1),
                        max: MAX_DEPTH,
                    });
                }
            }
            ')' | ']' | '}' => depth = depth.saturating_sub(1),
            _ => {}
        }
    }
    Ok(())
}

/// The token starting at byte `pos` for "found ..." in messages.
fn found_at(src: &str, pos: usize) -> (String, Span) {
    let rest = &src[pos.min(src.len())..];
    let mut chars = rest.char_indices();
    match chars.next() {
        None => ("end of input".to_string(), Span::new(src.len(), src.len())),
        Some((_, c)) => {
            let len = if c.is_ascii_alphanumeric() || c == '_' {
                rest.find(|ch: char| !(ch.is_ascii_alphanumeric() || ch == '_' || ch == '.'))
                    .unwrap_or(rest.len())
            } else {
                let two: String = rest.chars().take(2).collect();
                if ["==", "&&", "||", "!=", "<=", ">="].contains(&two.as_str()) {
                    2
                } else {
                    c.len_utf8()
                }
            };
            let tok = &rest[..len];
            (
                format!("`{}`", tok.escape_debug()),
                Span::new(pos, pos + len),
            )
        }
    }
}

fn syntax_error(src: &str, e: pest::error::Error<Rule>) -> ExprError {
    let pos = match e.location {
        pest::error::InputLocation::Pos(p) => p,
        pest::error::InputLocation::Span((s, _)) => s,
    };
    let mut expected: Vec<String> = Vec::new();
    if let pest::error::ErrorVariant::ParsingError { positives, .. } = &e.variant {
        for r in positives {
            let n = rule_name(*r).to_string();
            if !expected.contains(&n) {
                expected.push(n);
            }
        }
    }
    // Operators after a complete operand read better as one item.
    let ops = ["`&&`", "`==`", "`+` or `-`", "`*` or `/`"];
    if expected.iter().any(|e| ops.contains(&e.as_str())) {
        expected.retain(|e| !ops.contains(&e.as_str()));
        expected.insert(0, "an operator (`+ - * / == &&`)".to_string());
    }
    if let Some(i) = expected.iter().position(|e| e == "end of input") {
        let eoi = expected.remove(i);
        expected.push(eoi);
    }
    if expected.is_empty() {
        expected.push("an expression".to_string());
    }
    let (found, span) = found_at(src, pos);
    let rest = &src[pos.min(src.len())..];
    let hint = if rest.starts_with('=') && !rest.starts_with("==") {
        Some("use `==` for equality".to_string())
    } else if rest.starts_with("||") {
        Some("disjunction is not supported: write separate hypotheses".to_string())
    } else if rest.starts_with('&') && !rest.starts_with("&&") {
        Some("use `&&` for conjunction".to_string())
    } else if rest.starts_with('^') {
        Some("there is no power operator: write `x * x`".to_string())
    } else if rest.starts_with(['<', '>', '!']) {
        Some("only equality constraints `==` are supported".to_string())
    } else {
        None
    };
    ExprError::Syntax {
        span,
        expected,
        found,
        hint,
    }
}

/// Parse an expression into an AST with byte spans. Enforces [`MAX_LEN`] and
/// [`MAX_DEPTH`]; never panics.
pub fn parse(src: &str) -> Result<Expr, ExprError> {
    precheck(src)?;
    let mut pairs = ExprParser::parse(Rule::expression, src).map_err(|e| syntax_error(src, e))?;
    let top = pairs.next().and_then(|p| p.into_inner().next());
    match top {
        Some(conj) => build(conj).map(|(e, _)| e),
        None => Err(ExprError::Syntax {
            span: Span::new(0, src.len()),
            expected: vec!["an expression".into()],
            found: "end of input".into(),
            hint: None,
        }),
    }
}

fn span_of(p: &Pair<Rule>) -> Span {
    let s = p.as_span();
    Span::new(s.start(), s.end())
}

/// An expression with its tree depth.
type D = (Expr, usize);

fn mk(kind: ExprKind, span: Span, depth: usize) -> Result<D, ExprError> {
    if depth > MAX_DEPTH {
        return Err(ExprError::TooDeep {
            span,
            max: MAX_DEPTH,
        });
    }
    Ok((Expr { kind, span }, depth))
}

fn binop(s: &str) -> BinOp {
    match s {
        "+" => BinOp::Add,
        "-" => BinOp::Sub,
        "*" => BinOp::Mul,
        "/" => BinOp::Div,
        "==" => BinOp::Eq,
        _ => BinOp::And,
    }
}

/// Build the AST from a parse pair. Depth is bounded by the bracket precheck
/// (recursion through parentheses and arguments) and by [`mk`] (operator chains).
fn build(p: Pair<Rule>) -> Result<D, ExprError> {
    let span = span_of(&p);
    match p.as_rule() {
        Rule::conj | Rule::sum | Rule::product | Rule::cmp => {
            let is_cmp = p.as_rule() == Rule::cmp;
            let mut inner = p.into_inner();
            let first = inner.next().ok_or_else(|| internal(span))?;
            let (mut acc, mut depth) = build(first)?;
            let mut n_ops = 0;
            while let Some(op) = inner.next() {
                let op_span = span_of(&op);
                n_ops += 1;
                if is_cmp && n_ops > 1 {
                    return Err(ExprError::ChainedComparison { span: op_span });
                }
                let (rhs, rd) = build(inner.next().ok_or_else(|| internal(span))?)?;
                let s = acc.span.to(rhs.span);
                (acc, depth) = mk(
                    ExprKind::Binary {
                        op: binop(op.as_str()),
                        op_span,
                        lhs: Box::new(acc),
                        rhs: Box::new(rhs),
                    },
                    s,
                    1 + depth.max(rd),
                )?;
            }
            Ok((acc, depth))
        }
        Rule::unary => {
            let mut negs = Vec::new();
            let mut operand = None;
            for q in p.into_inner() {
                if q.as_rule() == Rule::neg {
                    negs.push(span_of(&q));
                } else {
                    operand = Some(q);
                }
            }
            let operand = operand.ok_or_else(|| internal(span))?;
            if negs.len() >= MAX_DEPTH {
                return Err(ExprError::TooDeep {
                    span,
                    max: MAX_DEPTH,
                });
            }
            let (mut e, mut depth) = build(operand)?;
            for ns in negs.into_iter().rev() {
                let s = ns.to(e.span);
                (e, depth) = mk(ExprKind::Neg(Box::new(e)), s, depth + 1)?;
            }
            Ok((e, depth))
        }
        Rule::postfix => {
            let mut inner = p.into_inner();
            let (mut e, mut depth) = build(inner.next().ok_or_else(|| internal(span))?)?;
            for m in inner {
                let id = m
                    .into_inner()
                    .find(|q| q.as_rule() == Rule::ident)
                    .ok_or_else(|| internal(span))?;
                let name_span = span_of(&id);
                let s = e.span.to(name_span);
                (e, depth) = mk(
                    ExprKind::Member {
                        base: Box::new(e),
                        name: id.as_str().to_string(),
                        name_span,
                    },
                    s,
                    depth + 1,
                )?;
            }
            Ok((e, depth))
        }
        Rule::primary | Rule::paren | Rule::expression => {
            let q = p
                .into_inner()
                .find(|q| !matches!(q.as_rule(), Rule::lparen | Rule::rparen))
                .ok_or_else(|| internal(span))?;
            let (mut e, depth) = build(q)?;
            if span.start < e.span.start || span.end > e.span.end {
                // keep parentheses in the node's span so that errors point at `(...)`
                e.span = span;
            }
            Ok((e, depth))
        }
        Rule::call => {
            let mut inner = p.into_inner();
            let id = inner.next().ok_or_else(|| internal(span))?;
            let name_span = span_of(&id);
            let mut args = Vec::new();
            let mut depth = 0;
            if let Some(a) = inner.find(|q| q.as_rule() == Rule::args) {
                for q in a.into_inner().filter(|q| q.as_rule() != Rule::comma) {
                    let (e, d) = build(q)?;
                    depth = depth.max(d);
                    args.push(e);
                }
            }
            mk(
                ExprKind::Call {
                    name: id.as_str().to_string(),
                    name_span,
                    args,
                },
                span,
                depth + 1,
            )
        }
        Rule::ident => Ok((
            Expr {
                kind: ExprKind::Ident(p.as_str().to_string()),
                span,
            },
            1,
        )),
        Rule::number => {
            let text = p.as_str();
            match text.parse::<f64>() {
                Ok(v) if v.is_finite() => Ok((
                    Expr {
                        kind: ExprKind::Num(v),
                        span,
                    },
                    1,
                )),
                _ => Err(ExprError::BadNumber {
                    span,
                    text: text.to_string(),
                }),
            }
        }
        Rule::EOI
        | Rule::WHITESPACE
        | Rule::args
        | Rule::member
        | Rule::and_op
        | Rule::eq_op
        | Rule::add_op
        | Rule::mul_op
        | Rule::neg
        | Rule::lparen
        | Rule::rparen
        | Rule::comma
        | Rule::dot => Err(internal(span)),
    }
}

/// A parse tree that does not match the grammar's shape (cannot happen with the
/// shipped grammar); reported as a syntax error rather than a panic.
fn internal(span: Span) -> ExprError {
    ExprError::Syntax {
        span,
        expected: vec!["an expression".into()],
        found: "an unexpected token".into(),
        hint: None,
    }
}
