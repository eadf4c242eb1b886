//! Expressions: arithmetic in net files, and measures over markings.
//!
//! One grammar serves three uses:
//!
//! - **Constant arithmetic** in PNPRO files, where a marking, a delay, a weight
//!   or a multiplicity may be `N`, `2*N+1` or `lambda/3`.
//! - **Marking predicates** in the PRISM/Storm syntax: `M3on > 0 & M3go = 0`,
//!   with `&`, `|`, `!`, `=`, `!=`, `<`, `<=`, `>`, `>=` and parentheses
//!   (`&&`, `||` and `==` are accepted as well).
//! - **Measures**: `P(pred)` is the probability that a marking satisfies the
//!   predicate, `E(expr)` the mean of a marking expression (`E(P1)` is the mean
//!   number of tokens in `P1`), `X(t)` the throughput of transition `t`.
//!   Measures combine with arithmetic: `P(P1 > 0) + P(P2 > 0)`. A bare
//!   predicate such as `P5 > 0` means `P(P5 > 0)`, as in Storm; a bare
//!   arithmetic expression over places such as `P1 + P2` means `E(P1 + P2)`.
//!
//! Precedence, loosest first: `|`, `&`, `!`, comparisons, `+ -`, `* /`, unary `-`.
//! Booleans are 1 and 0.

use thiserror::Error;

/// A parse or evaluation error, with the position in the source text.
#[derive(Debug, Error, PartialEq)]
pub enum ExprError {
    /// The text does not parse.
    #[error("in expression `{text}` at column {column}: {message}")]
    Syntax {
        /// The whole expression.
        text: String,
        /// 1-based column.
        column: usize,
        /// What was expected.
        message: String,
    },
    /// A name that is neither a constant, a place nor a transition.
    #[error("in expression `{text}`: unknown name `{name}`{hint}")]
    UnknownName {
        /// The whole expression.
        text: String,
        /// The name.
        name: String,
        /// Where it was looked up.
        hint: String,
    },
    /// Division by zero while folding constants.
    #[error("in expression `{0}`: division by zero")]
    DivisionByZero(String),
    /// A measure call used in the wrong place, such as `P(X(t))`.
    #[error("in expression `{text}`: {message}")]
    Misuse {
        /// The whole expression.
        text: String,
        /// What is wrong.
        message: String,
    },
}

/// Binary operators.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BinOp {
    /// `+`
    Add,
    /// `-`
    Sub,
    /// `*`
    Mul,
    /// `/`
    Div,
    /// `=`
    Eq,
    /// `!=`
    Ne,
    /// `<`
    Lt,
    /// `<=`
    Le,
    /// `>`
    Gt,
    /// `>=`
    Ge,
    /// `&`
    And,
    /// `|`
    Or,
}

impl BinOp {
    fn apply(self, a: f64, b: f64) -> f64 {
        let bool_f = |c: bool| if c { 1.0 } else { 0.0 };
        match self {
            BinOp::Add => a + b,
            BinOp::Sub => a - b,
            BinOp::Mul => a * b,
            BinOp::Div => a / b,
            BinOp::Eq => bool_f(a == b),
            BinOp::Ne => bool_f(a != b),
            BinOp::Lt => bool_f(a < b),
            BinOp::Le => bool_f(a <= b),
            BinOp::Gt => bool_f(a > b),
            BinOp::Ge => bool_f(a >= b),
            BinOp::And => bool_f(a != 0.0 && b != 0.0),
            BinOp::Or => bool_f(a != 0.0 || b != 0.0),
        }
    }

    fn is_boolean(self) -> bool {
        !matches!(self, BinOp::Add | BinOp::Sub | BinOp::Mul | BinOp::Div)
    }

    fn symbol(self) -> &'static str {
        match self {
            BinOp::Add => "+",
            BinOp::Sub => "-",
            BinOp::Mul => "*",
            BinOp::Div => "/",
            BinOp::Eq => "=",
            BinOp::Ne => "!=",
            BinOp::Lt => "<",
            BinOp::Le => "<=",
            BinOp::Gt => ">",
            BinOp::Ge => ">=",
            BinOp::And => "&",
            BinOp::Or => "|",
        }
    }
}

/// A parsed expression.
#[derive(Debug, Clone, PartialEq)]
pub enum Expr {
    /// A number.
    Num(f64),
    /// A name: a constant, a place or a transition, by context.
    Name(String),
    /// Unary minus.
    Neg(Box<Expr>),
    /// Logical not.
    Not(Box<Expr>),
    /// A binary operation.
    Bin(BinOp, Box<Expr>, Box<Expr>),
    /// A call `f(arg)`.
    Call(String, Box<Expr>),
}

impl std::fmt::Display for Expr {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Expr::Num(v) => write!(f, "{v}"),
            Expr::Name(n) => write!(f, "{n}"),
            Expr::Neg(e) => write!(f, "-({e})"),
            Expr::Not(e) => write!(f, "!({e})"),
            Expr::Bin(op, a, b) => write!(f, "({a} {} {b})", op.symbol()),
            Expr::Call(n, a) => write!(f, "{n}({a})"),
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
enum Tok {
    Num(f64),
    Ident(String),
    Op(&'static str),
    LParen,
    RParen,
}

/// The deepest an expression may nest: parentheses, calls, `!` and unary
/// `-`, each a level of the recursive-descent parser.
pub const MAX_NESTING: usize = 200;

/// The deepest an expression tree may be: a chain of binary operators such
/// as a sum of many terms adds a level per operator. Every walk over the
/// tree (compiling, evaluating, dropping it) recurses this deep, so the
/// limit keeps them all far from the end of a thread's stack.
pub const MAX_DEPTH: usize = 1000;

/// The 1-based column of byte offset `at`, counted in characters.
fn column_of(text: &str, at: usize) -> usize {
    text.get(..at).map_or(at, |s| s.chars().count()) + 1
}

/// True for a character that may start a name: a letter of any script, or `_`.
fn starts_name(c: char) -> bool {
    c.is_alphabetic() || c == '_'
}

/// True for a character that may continue a name.
fn continues_name(c: char) -> bool {
    c.is_alphanumeric() || c == '_'
}

/// Where the number that starts at byte `i` ends: digits and dots, then
/// an exponent if digits follow its `e` (and sign). ASCII only, so the end
/// is a character boundary.
fn number_end(bytes: &[u8], mut i: usize) -> usize {
    while i < bytes.len() && (bytes[i].is_ascii_digit() || bytes[i] == b'.') {
        i += 1;
    }
    if i < bytes.len() && (bytes[i] == b'e' || bytes[i] == b'E') {
        let mut j = i + 1;
        if j < bytes.len() && (bytes[j] == b'+' || bytes[j] == b'-') {
            j += 1;
        }
        if j < bytes.len() && bytes[j].is_ascii_digit() {
            i = j;
            while i < bytes.len() && bytes[i].is_ascii_digit() {
                i += 1;
            }
        }
    }
    i
}

fn tokenize(text: &str) -> Result<Vec<(Tok, usize)>, ExprError> {
    let bytes = text.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    let syntax = |at: usize, message: &str| ExprError::Syntax {
        text: text.to_string(),
        column: column_of(text, at),
        message: message.to_string(),
    };
    // `i` always sits on a character boundary: it moves by whole
    // characters, or by bytes only over ASCII.
    while let Some(c) = text.get(i..).and_then(|rest| rest.chars().next()) {
        if c.is_whitespace() {
            i += c.len_utf8();
            continue;
        }
        let start = i;
        if c.is_ascii_digit() || (c == '.' && bytes.get(i + 1).is_some_and(u8::is_ascii_digit)) {
            i = number_end(bytes, start);
            let s = &text[start..i];
            let v: f64 = s.parse().map_err(|_| syntax(start, "malformed number"))?;
            out.push((Tok::Num(v), start));
            continue;
        }
        if starts_name(c) {
            let len = text[start..]
                .char_indices()
                .find(|&(_, c)| !continues_name(c))
                .map_or(text.len() - start, |(k, _)| k);
            i = start + len;
            out.push((Tok::Ident(text[start..i].to_string()), start));
            continue;
        }
        // Two-character operators are ASCII, so comparing bytes is enough.
        let two: &[u8] = bytes.get(i..i + 2).unwrap_or(&[]);
        let op: &'static str = match two {
            b"<=" => "<=",
            b">=" => ">=",
            b"!=" => "!=",
            b"==" => "=",
            b"&&" => "&",
            b"||" => "|",
            _ => match c {
                '+' => "+",
                '-' => "-",
                '*' => "*",
                '/' => "/",
                '<' => "<",
                '>' => ">",
                '=' => "=",
                '&' => "&",
                '|' => "|",
                '!' => "!",
                '(' => {
                    out.push((Tok::LParen, start));
                    i += 1;
                    continue;
                }
                ')' => {
                    out.push((Tok::RParen, start));
                    i += 1;
                    continue;
                }
                _ => {
                    return Err(syntax(
                        start,
                        &format!("unexpected character `{}`", c.escape_debug()),
                    ))
                }
            },
        };
        i += if matches!(two, b"<=" | b">=" | b"!=" | b"==" | b"&&" | b"||") {
            2
        } else {
            1
        };
        out.push((Tok::Op(op), start));
    }
    Ok(out)
}

/// An expression and the depth of its tree.
type Parsed = (Expr, usize);

struct Parser<'a> {
    text: &'a str,
    toks: Vec<(Tok, usize)>,
    pos: usize,
    /// Levels of recursion entered, at most [`MAX_NESTING`].
    nesting: usize,
}

impl Parser<'_> {
    fn peek(&self) -> Option<&Tok> {
        self.toks.get(self.pos).map(|(t, _)| t)
    }

    fn column(&self) -> usize {
        column_of(
            self.text,
            self.toks.get(self.pos).map_or(self.text.len(), |(_, c)| *c),
        )
    }

    fn error(&self, message: &str) -> ExprError {
        ExprError::Syntax {
            text: self.text.to_string(),
            column: self.column(),
            message: message.to_string(),
        }
    }

    fn eat_op(&mut self, ops: &[&'static str]) -> Option<&'static str> {
        if let Some(Tok::Op(o)) = self.peek() {
            let o = *o;
            if ops.contains(&o) {
                self.pos += 1;
                return Some(o);
            }
        }
        None
    }

    /// Runs `f` one level of nesting deeper, refusing to go past [`MAX_NESTING`].
    fn nested(
        &mut self,
        f: impl FnOnce(&mut Self) -> Result<Parsed, ExprError>,
    ) -> Result<Parsed, ExprError> {
        if self.nesting >= MAX_NESTING {
            return Err(self.error(&format!(
                "the expression nests more than {MAX_NESTING} levels deep (parentheses, calls, `!` and unary `-`)"
            )));
        }
        self.nesting += 1;
        let r = f(self);
        self.nesting -= 1;
        r
    }

    /// A node over children of depth `depth`, refused past [`MAX_DEPTH`].
    fn node(&self, e: Expr, depth: usize) -> Result<Parsed, ExprError> {
        if depth + 1 > MAX_DEPTH {
            return Err(self.error(&format!(
                "the expression is more than {MAX_DEPTH} operators deep (each operator of a long chain such as a sum counts)"
            )));
        }
        Ok((e, depth + 1))
    }

    fn bin(&self, op: BinOp, (a, da): Parsed, (b, db): Parsed) -> Result<Parsed, ExprError> {
        self.node(Expr::Bin(op, Box::new(a), Box::new(b)), da.max(db))
    }

    fn or(&mut self) -> Result<Parsed, ExprError> {
        let mut lhs = self.and()?;
        while self.eat_op(&["|"]).is_some() {
            let rhs = self.and()?;
            lhs = self.bin(BinOp::Or, lhs, rhs)?;
        }
        Ok(lhs)
    }

    fn and(&mut self) -> Result<Parsed, ExprError> {
        let mut lhs = self.not()?;
        while self.eat_op(&["&"]).is_some() {
            let rhs = self.not()?;
            lhs = self.bin(BinOp::And, lhs, rhs)?;
        }
        Ok(lhs)
    }

    fn not(&mut self) -> Result<Parsed, ExprError> {
        if self.eat_op(&["!"]).is_some() {
            let (a, d) = self.nested(Self::not)?;
            return self.node(Expr::Not(Box::new(a)), d);
        }
        self.cmp()
    }

    fn cmp(&mut self) -> Result<Parsed, ExprError> {
        let lhs = self.sum()?;
        let op = match self.eat_op(&["=", "!=", "<", "<=", ">", ">="]) {
            Some("=") => BinOp::Eq,
            Some("!=") => BinOp::Ne,
            Some("<") => BinOp::Lt,
            Some("<=") => BinOp::Le,
            Some(">") => BinOp::Gt,
            Some(">=") => BinOp::Ge,
            _ => return Ok(lhs),
        };
        let rhs = self.sum()?;
        self.bin(op, lhs, rhs)
    }

    fn sum(&mut self) -> Result<Parsed, ExprError> {
        let mut lhs = self.prod()?;
        while let Some(o) = self.eat_op(&["+", "-"]) {
            let op = if o == "+" { BinOp::Add } else { BinOp::Sub };
            let rhs = self.prod()?;
            lhs = self.bin(op, lhs, rhs)?;
        }
        Ok(lhs)
    }

    fn prod(&mut self) -> Result<Parsed, ExprError> {
        let mut lhs = self.unary()?;
        while let Some(o) = self.eat_op(&["*", "/"]) {
            let op = if o == "*" { BinOp::Mul } else { BinOp::Div };
            let rhs = self.unary()?;
            lhs = self.bin(op, lhs, rhs)?;
        }
        Ok(lhs)
    }

    fn unary(&mut self) -> Result<Parsed, ExprError> {
        if self.eat_op(&["-"]).is_some() {
            let (a, d) = self.nested(Self::unary)?;
            return self.node(Expr::Neg(Box::new(a)), d);
        }
        if self.eat_op(&["+"]).is_some() {
            return self.nested(Self::unary);
        }
        self.primary()
    }

    fn primary(&mut self) -> Result<Parsed, ExprError> {
        match self.peek().cloned() {
            Some(Tok::Num(v)) => {
                self.pos += 1;
                Ok((Expr::Num(v), 1))
            }
            Some(Tok::Ident(name)) => {
                self.pos += 1;
                if self.peek() == Some(&Tok::LParen) {
                    self.pos += 1;
                    let (arg, d) = self.nested(Self::or)?;
                    self.expect_rparen()?;
                    self.node(Expr::Call(name, Box::new(arg)), d)
                } else {
                    Ok((Expr::Name(name), 1))
                }
            }
            Some(Tok::LParen) => {
                self.pos += 1;
                let e = self.nested(Self::or)?;
                self.expect_rparen()?;
                Ok(e)
            }
            Some(_) => Err(self.error("expected a number, a name or `(`")),
            None => Err(self.error("unexpected end of expression")),
        }
    }

    fn expect_rparen(&mut self) -> Result<(), ExprError> {
        if self.peek() == Some(&Tok::RParen) {
            self.pos += 1;
            Ok(())
        } else {
            Err(self.error("expected `)`"))
        }
    }
}

/// Parses an expression.
pub fn parse(text: &str) -> Result<Expr, ExprError> {
    let toks = tokenize(text)?;
    let mut p = Parser {
        text,
        toks,
        pos: 0,
        nesting: 0,
    };
    let (e, _) = p.or()?;
    if p.pos != p.toks.len() {
        return Err(p.error("unexpected token after the end of the expression"));
    }
    Ok(e)
}

/// Evaluates a constant expression; `lookup` resolves names.
pub fn eval_const(
    text: &str,
    lookup: &dyn Fn(&str) -> Option<f64>,
    hint: &str,
) -> Result<f64, ExprError> {
    fn go(
        e: &Expr,
        text: &str,
        lookup: &dyn Fn(&str) -> Option<f64>,
        hint: &str,
    ) -> Result<f64, ExprError> {
        Ok(match e {
            Expr::Num(v) => *v,
            Expr::Name(n) => lookup(n).ok_or_else(|| ExprError::UnknownName {
                text: text.to_string(),
                name: n.clone(),
                hint: hint.to_string(),
            })?,
            Expr::Neg(a) => -go(a, text, lookup, hint)?,
            Expr::Not(a) => {
                if go(a, text, lookup, hint)? == 0.0 {
                    1.0
                } else {
                    0.0
                }
            }
            Expr::Bin(op, a, b) => {
                let x = go(a, text, lookup, hint)?;
                let y = go(b, text, lookup, hint)?;
                if *op == BinOp::Div && y == 0.0 {
                    return Err(ExprError::DivisionByZero(text.to_string()));
                }
                op.apply(x, y)
            }
            Expr::Call(name, arg) => {
                let x = go(arg, text, lookup, hint)?;
                match name.as_str() {
                    "floor" => x.floor(),
                    "ceil" => x.ceil(),
                    "abs" => x.abs(),
                    _ => {
                        return Err(ExprError::Misuse {
                            text: text.to_string(),
                            message: format!("unknown function `{name}`"),
                        })
                    }
                }
            }
        })
    }
    go(&parse(text)?, text, lookup, hint)
}

/// An expression over a marking, with place names resolved to indices.
#[derive(Debug, Clone, PartialEq)]
pub enum MarkingExpr {
    /// A constant.
    Num(f64),
    /// Tokens in a place.
    Tokens(usize),
    /// Unary minus.
    Neg(Box<MarkingExpr>),
    /// Logical not.
    Not(Box<MarkingExpr>),
    /// A binary operation.
    Bin(BinOp, Box<MarkingExpr>, Box<MarkingExpr>),
}

impl MarkingExpr {
    /// Value at a marking; booleans are 1 and 0.
    pub fn eval(&self, m: &[u32]) -> f64 {
        match self {
            MarkingExpr::Num(v) => *v,
            MarkingExpr::Tokens(p) => f64::from(m[*p]),
            MarkingExpr::Neg(a) => -a.eval(m),
            MarkingExpr::Not(a) => {
                if a.eval(m) == 0.0 {
                    1.0
                } else {
                    0.0
                }
            }
            MarkingExpr::Bin(op, a, b) => op.apply(a.eval(m), b.eval(m)),
        }
    }

    /// Whether the marking satisfies the expression read as a predicate.
    pub fn holds(&self, m: &[u32]) -> bool {
        self.eval(m) != 0.0
    }
}

/// A measure: arithmetic over probabilities, means and throughputs.
#[derive(Debug, Clone, PartialEq)]
pub enum Measure {
    /// A constant.
    Num(f64),
    /// `P(pred)`, as the index of an atom in [`CompiledMeasures::atoms`].
    Prob(usize),
    /// `E(expr)`, as the index of an atom.
    Mean(usize),
    /// `X(t)`, the throughput of transition `t`.
    Throughput(usize),
    /// Unary minus.
    Neg(Box<Measure>),
    /// A binary operation.
    Bin(BinOp, Box<Measure>, Box<Measure>),
}

/// Measures compiled against a net. Every `P(...)` and `E(...)` becomes an
/// *atom*: a marking expression whose expectation the solver computes in one
/// pass over the states, however many measures share it.
#[derive(Debug, Clone, Default)]
pub struct CompiledMeasures {
    /// Marking expressions whose expectations are needed.
    pub atoms: Vec<MarkingExpr>,
    /// `(name, measure)` in declaration order.
    pub measures: Vec<(String, Measure)>,
}

impl CompiledMeasures {
    /// Compiles `expr` and adds it under `name`.
    pub fn add(
        &mut self,
        name: &str,
        expr: &str,
        place: &dyn Fn(&str) -> Option<usize>,
        transition: &dyn Fn(&str) -> Option<usize>,
    ) -> Result<(), ExprError> {
        let e = parse(expr)?;
        let ctx = Ctx {
            text: expr,
            place,
            transition,
        };
        let m = if contains_call(&e) {
            ctx.measure(&e, self)?
        } else if is_boolean(&e) {
            let a = ctx.marking(&e)?;
            Measure::Prob(self.atom(a))
        } else {
            let a = ctx.marking(&e)?;
            Measure::Mean(self.atom(a))
        };
        self.measures.push((name.to_string(), m));
        Ok(())
    }

    fn atom(&mut self, a: MarkingExpr) -> usize {
        if let Some(i) = self.atoms.iter().position(|x| *x == a) {
            return i;
        }
        self.atoms.push(a);
        self.atoms.len() - 1
    }

    /// Evaluates measure `i` given the atoms' expectations and throughputs.
    pub fn eval(&self, i: usize, atoms: &[f64], throughput: &dyn Fn(usize) -> f64) -> f64 {
        fn go(m: &Measure, atoms: &[f64], x: &dyn Fn(usize) -> f64) -> f64 {
            match m {
                Measure::Num(v) => *v,
                Measure::Prob(a) | Measure::Mean(a) => atoms[*a],
                Measure::Throughput(t) => x(*t),
                Measure::Neg(a) => -go(a, atoms, x),
                Measure::Bin(op, a, b) => op.apply(go(a, atoms, x), go(b, atoms, x)),
            }
        }
        go(&self.measures[i].1, atoms, throughput)
    }

    /// The transitions whose throughput some measure needs.
    pub fn throughputs_needed(&self) -> Vec<usize> {
        fn go(m: &Measure, out: &mut Vec<usize>) {
            match m {
                Measure::Throughput(t) if !out.contains(t) => out.push(*t),
                Measure::Neg(a) => go(a, out),
                Measure::Bin(_, a, b) => {
                    go(a, out);
                    go(b, out);
                }
                _ => {}
            }
        }
        let mut out = Vec::new();
        for (_, m) in &self.measures {
            go(m, &mut out);
        }
        out
    }
}

fn contains_call(e: &Expr) -> bool {
    match e {
        Expr::Call(..) => true,
        Expr::Neg(a) | Expr::Not(a) => contains_call(a),
        Expr::Bin(_, a, b) => contains_call(a) || contains_call(b),
        _ => false,
    }
}

fn is_boolean(e: &Expr) -> bool {
    match e {
        Expr::Not(_) => true,
        Expr::Bin(op, ..) => op.is_boolean(),
        _ => false,
    }
}

struct Ctx<'a> {
    text: &'a str,
    place: &'a dyn Fn(&str) -> Option<usize>,
    transition: &'a dyn Fn(&str) -> Option<usize>,
}

impl Ctx<'_> {
    fn misuse(&self, message: String) -> ExprError {
        ExprError::Misuse {
            text: self.text.to_string(),
            message,
        }
    }

    fn marking(&self, e: &Expr) -> Result<MarkingExpr, ExprError> {
        Ok(match e {
            Expr::Num(v) => MarkingExpr::Num(*v),
            Expr::Name(n) => {
                MarkingExpr::Tokens((self.place)(n).ok_or_else(|| ExprError::UnknownName {
                    text: self.text.to_string(),
                    name: n.clone(),
                    hint: " (expected a place)".to_string(),
                })?)
            }
            Expr::Neg(a) => MarkingExpr::Neg(Box::new(self.marking(a)?)),
            Expr::Not(a) => MarkingExpr::Not(Box::new(self.marking(a)?)),
            Expr::Bin(op, a, b) => {
                MarkingExpr::Bin(*op, Box::new(self.marking(a)?), Box::new(self.marking(b)?))
            }
            Expr::Call(name, _) => {
                return Err(self.misuse(format!(
                    "`{name}(...)` cannot stand inside a marking expression"
                )))
            }
        })
    }

    fn measure(&self, e: &Expr, out: &mut CompiledMeasures) -> Result<Measure, ExprError> {
        Ok(match e {
            Expr::Num(v) => Measure::Num(*v),
            Expr::Name(n) => {
                return Err(self.misuse(format!(
                    "`{n}` must be inside P(...), E(...) or X(...) when the measure uses them"
                )))
            }
            Expr::Neg(a) => Measure::Neg(Box::new(self.measure(a, out)?)),
            Expr::Not(_) => return Err(self.misuse("`!` applies to predicates only".into())),
            Expr::Bin(op, a, b) => Measure::Bin(
                *op,
                Box::new(self.measure(a, out)?),
                Box::new(self.measure(b, out)?),
            ),
            Expr::Call(name, arg) => match name.as_str() {
                "P" => Measure::Prob(out.atom(self.marking(arg)?)),
                "E" => Measure::Mean(out.atom(self.marking(arg)?)),
                "X" => {
                    let Expr::Name(t) = arg.as_ref() else {
                        return Err(self.misuse("X(...) takes one transition name".into()));
                    };
                    Measure::Throughput((self.transition)(t).ok_or_else(|| {
                        ExprError::UnknownName {
                            text: self.text.to_string(),
                            name: t.clone(),
                            hint: " (expected a transition)".to_string(),
                        }
                    })?)
                }
                _ => {
                    return Err(self.misuse(format!(
                        "unknown measure `{name}`; expected P(...), E(...) or X(...)"
                    )))
                }
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arithmetic_respects_precedence() {
        let v = eval_const("2*N+1 - 6/3", &|n| (n == "N").then_some(3.0), "").unwrap();
        assert_eq!(v, 5.0);
        assert_eq!(eval_const("-(1+2)*2", &|_| None, "").unwrap(), -6.0);
        assert_eq!(eval_const("1.5e2", &|_| None, "").unwrap(), 150.0);
    }

    #[test]
    fn unknown_constant_is_named() {
        let err = eval_const("lambda*2", &|_| None, "").unwrap_err();
        assert!(matches!(err, ExprError::UnknownName { ref name, .. } if name == "lambda"));
    }

    #[test]
    fn syntax_error_reports_column() {
        let err = parse("a > (1 +").unwrap_err();
        assert!(
            matches!(err, ExprError::Syntax { column: 9, .. }),
            "{err:?}"
        );
        assert!(parse("a $ b").is_err());
    }

    fn places(n: &str) -> Option<usize> {
        ["M3on", "M3go", "x"].iter().position(|p| *p == n)
    }

    #[test]
    fn storm_predicate_evaluates_on_markings() {
        let mut c = CompiledMeasures::default();
        c.add("m", "M3on > 0 & M3go = 0", &places, &|_| None)
            .unwrap();
        assert_eq!(c.measures[0].1, Measure::Prob(0));
        assert!(c.atoms[0].holds(&[1, 0, 0]));
        assert!(!c.atoms[0].holds(&[1, 1, 0]));
        assert!(!c.atoms[0].holds(&[0, 0, 0]));
    }

    #[test]
    fn boolean_operators_and_negation() {
        let e = CompiledMeasures::default();
        drop(e);
        let mut c = CompiledMeasures::default();
        c.add("m", "!(x >= 2) | M3go != 0 && M3on <= 1", &places, &|_| {
            None
        })
        .unwrap();
        assert!(c.atoms[0].holds(&[0, 0, 1]));
        assert!(!c.atoms[0].holds(&[0, 0, 2]));
        assert!(c.atoms[0].holds(&[1, 1, 2]));
    }

    #[test]
    fn measures_combine_probabilities_means_and_throughputs() {
        let mut c = CompiledMeasures::default();
        c.add("u", "P(x > 0) + 2*E(M3on) - X(t)", &places, &|n| {
            (n == "t").then_some(0)
        })
        .unwrap();
        assert_eq!(c.atoms.len(), 2);
        let v = c.eval(0, &[0.25, 1.5], &|_| 0.5);
        assert!((v - (0.25 + 3.0 - 0.5)).abs() < 1e-15);
        assert_eq!(c.throughputs_needed(), vec![0]);
    }

    #[test]
    fn bare_arithmetic_measure_is_a_mean() {
        let mut c = CompiledMeasures::default();
        c.add("e", "M3on + x", &places, &|_| None).unwrap();
        assert_eq!(c.measures[0].1, Measure::Mean(0));
    }

    #[test]
    fn shared_atoms_are_computed_once() {
        let mut c = CompiledMeasures::default();
        c.add("a", "P(x > 0)", &places, &|_| None).unwrap();
        c.add("b", "x > 0", &places, &|_| None).unwrap();
        assert_eq!(c.atoms.len(), 1);
    }

    #[test]
    fn unknown_place_in_measure_is_named() {
        let mut c = CompiledMeasures::default();
        let err = c.add("a", "P(nope > 0)", &places, &|_| None).unwrap_err();
        assert!(err.to_string().contains("nope"));
    }

    #[test]
    fn non_ascii_measure_is_a_clear_error() {
        for text in ["€", "m=€", "P(x > 0) €", "x <€", "1 +€", "a !€", "(x)€€"] {
            let err = parse(text).unwrap_err();
            let ExprError::Syntax {
                column, message, ..
            } = &err
            else {
                panic!("{text}: {err:?}");
            };
            assert!(message.contains('€'), "{text}: {message}");
            // Columns count characters, not bytes.
            let at = text.chars().position(|c| c == '€').unwrap() + 1;
            assert_eq!(*column, at, "{text}");
        }
        // Every other non-ASCII character after every ASCII one, too.
        for c in ['Ä', 'é', '∑', '😀', '\u{a0}', '\u{300}', '\u{200b}'] {
            for before in ["", "x", "<", "!", "&", "|", "=", "1", "(", "P(", ".5"] {
                let text = format!("{before}{c}{c}");
                let _ = parse(&text);
                let _ = eval_const(&text, &|_| Some(1.0), "");
            }
        }
    }

    #[test]
    fn names_in_any_script_are_names() {
        let places = |n: &str| ["Ä", "λ_2", "日本"].iter().position(|p| *p == n);
        let mut c = CompiledMeasures::default();
        c.add("m", "P(Ä > 0) + E(λ_2) + E(日本)", &places, &|_| None)
            .unwrap();
        assert_eq!(c.atoms.len(), 3);
        assert_eq!(
            c.atoms[0],
            MarkingExpr::Bin(
                BinOp::Gt,
                Box::new(MarkingExpr::Tokens(0)),
                Box::new(MarkingExpr::Num(0.0))
            )
        );
    }

    /// Runs `f` on a thread with a small stack, as a test harness or a
    /// runtime worker might give: what is refused must be refused before
    /// it recurses deep enough to overflow it.
    fn on_a_small_stack<T: Send + 'static>(f: impl FnOnce() -> T + Send + 'static) -> T {
        std::thread::Builder::new()
            .stack_size(1024 * 1024)
            .spawn(f)
            .unwrap()
            .join()
            .unwrap()
    }

    #[test]
    fn deep_or_long_expressions_are_refused_without_overflowing_the_stack() {
        let n = 30_000;
        let cases = [
            format!("{}x{}", "(".repeat(6000), ")".repeat(6000)),
            format!("{}x", "!".repeat(n)),
            format!("{}x", "-".repeat(n)),
            format!("{}x", "+".repeat(n)),
            format!("{}1{}", "P(".repeat(6000), ")".repeat(6000)),
            vec!["x"; n].join(" + "),
            vec!["x"; n].join(" * "),
            vec!["x > 0"; n].join(" & "),
            vec!["x"; n].join(" - "),
            format!("{}x", "x * (".repeat(3000)) + &")".repeat(3000),
        ];
        for text in cases {
            let shown: String = text.chars().take(20).collect();
            let err = on_a_small_stack({
                let text = text.clone();
                move || parse(&text).unwrap_err()
            });
            assert!(
                matches!(&err, ExprError::Syntax { message, .. } if message.contains("deep")),
                "{shown}...: {err}"
            );
            let err = on_a_small_stack(move || {
                let mut c = CompiledMeasures::default();
                c.add("m", &text, &places, &|_| None).unwrap_err()
            });
            assert!(err.to_string().contains("deep"), "{shown}...: {err}");
        }
    }

    #[test]
    fn expressions_at_the_depth_limits_still_compile_and_evaluate() {
        on_a_small_stack(|| {
            let sum = vec!["x"; MAX_DEPTH].join(" + ");
            let mut c = CompiledMeasures::default();
            c.add("s", &sum, &places, &|_| None).unwrap();
            assert_eq!(c.atoms[0].eval(&[0, 0, 2]), 2.0 * MAX_DEPTH as f64);
            assert!(parse(&vec!["x"; MAX_DEPTH + 1].join(" + ")).is_err());
            let nested = format!("{}1{}", "(".repeat(MAX_NESTING), ")".repeat(MAX_NESTING));
            assert_eq!(eval_const(&nested, &|_| None, "").unwrap(), 1.0);
            let deeper = format!("({nested})");
            assert!(eval_const(&deeper, &|_| None, "").is_err());
            // Printing walks the tree too.
            let e = parse(&vec!["x"; MAX_DEPTH].join(" * ")).unwrap();
            assert!(e.to_string().len() > MAX_DEPTH);
        });
    }
}
