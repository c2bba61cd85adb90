//! Rule tables: local rules written in a scene file, after CD++'s `rule: {result} {delay}
//! {condition}`. Rows are tried in order; the first whose condition holds gives the next
//! state and its delay; if none holds, the cell keeps its state.
//!
//! A condition (or a result) is an expression over numbers: `(dx,dy)` is the state of the
//! neighbour at that offset (it must be a member of the neighbourhood), `count(v)` the number
//! of members other than the cell itself in state `v`, `random` a uniform number in [0, 1)
//! keyed by the cell and its evaluation counter, `input` the value on the space's input at
//! this instant (-1 if none), `time` the instant; `+ - * /`, comparisons `== != < <= > >=`,
//! `&&` / `and`, `||` / `or`, `!` / `not`, `true`, `false` and parentheses. True is 1.

use super::neighbourhood::Neighbourhood;
use super::rule::{coord_key, CellState, LocalRule, Neighbours, RuleCtx};

#[derive(Debug, Clone)]
enum Expr {
    Num(f64),
    Cell(usize),
    Count(Box<Expr>),
    Random,
    Input,
    Time,
    Not(Box<Expr>),
    Neg(Box<Expr>),
    Bin(Op, Box<Expr>, Box<Expr>),
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Op {
    Add,
    Sub,
    Mul,
    Div,
    Eq,
    Ne,
    Lt,
    Le,
    Gt,
    Ge,
    And,
    Or,
}

#[derive(Debug, Clone, PartialEq)]
enum Tok {
    Num(f64),
    Ident(String),
    Sym(&'static str),
}

fn tokenize(s: &str) -> Result<Vec<Tok>, String> {
    const SYMS: [&str; 19] = [
        "==", "!=", "<=", ">=", "&&", "||", "<", ">", "(", ")", ",", "+", "-", "*", "/", "!", "=",
        "&", "|",
    ];
    let b = s.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        let c = b[i] as char;
        if c.is_whitespace() {
            i += 1;
        } else if c.is_ascii_digit() || c == '.' {
            let start = i;
            while i < b.len() && ((b[i] as char).is_ascii_digit() || b[i] == b'.' || b[i] == b'e') {
                i += 1;
            }
            let text = &s[start..i];
            out.push(Tok::Num(
                text.parse()
                    .map_err(|_| format!("'{text}' is not a number"))?,
            ));
        } else if c.is_ascii_alphabetic() || c == '_' {
            let start = i;
            while i < b.len() && ((b[i] as char).is_ascii_alphanumeric() || b[i] == b'_') {
                i += 1;
            }
            out.push(Tok::Ident(s[start..i].to_owned()));
        } else {
            let sym = SYMS
                .iter()
                .find(|sym| s[i..].starts_with(**sym))
                .ok_or_else(|| format!("unexpected character '{c}'"))?;
            if matches!(*sym, "=" | "&" | "|") {
                return Err(format!("'{sym}' is not an operator (write '{sym}{sym}')"));
            }
            out.push(Tok::Sym(sym));
            i += sym.len();
        }
    }
    Ok(out)
}

struct Parser<'a> {
    toks: Vec<Tok>,
    at: usize,
    nb: &'a Neighbourhood,
}

impl Parser<'_> {
    fn peek(&self) -> Option<&Tok> {
        self.toks.get(self.at)
    }

    fn eat_sym(&mut self, s: &str) -> bool {
        if matches!(self.peek(), Some(Tok::Sym(x)) if *x == s) {
            self.at += 1;
            true
        } else {
            false
        }
    }

    fn eat_word(&mut self, w: &str) -> bool {
        if matches!(self.peek(), Some(Tok::Ident(x)) if x == w) {
            self.at += 1;
            true
        } else {
            false
        }
    }

    fn expect(&mut self, s: &str) -> Result<(), String> {
        if self.eat_sym(s) {
            Ok(())
        } else {
            Err(format!("expected '{s}' at {}", self.where_()))
        }
    }

    fn where_(&self) -> String {
        match self.peek() {
            None => "the end".into(),
            Some(Tok::Num(n)) => format!("'{n}'"),
            Some(Tok::Ident(w)) => format!("'{w}'"),
            Some(Tok::Sym(s)) => format!("'{s}'"),
        }
    }

    fn or(&mut self) -> Result<Expr, String> {
        let mut e = self.and()?;
        while self.eat_sym("||") || self.eat_word("or") {
            e = Expr::Bin(Op::Or, Box::new(e), Box::new(self.and()?));
        }
        Ok(e)
    }

    fn and(&mut self) -> Result<Expr, String> {
        let mut e = self.cmp()?;
        while self.eat_sym("&&") || self.eat_word("and") {
            e = Expr::Bin(Op::And, Box::new(e), Box::new(self.cmp()?));
        }
        Ok(e)
    }

    fn cmp(&mut self) -> Result<Expr, String> {
        let e = self.sum()?;
        for (s, op) in [
            ("==", Op::Eq),
            ("!=", Op::Ne),
            ("<=", Op::Le),
            (">=", Op::Ge),
            ("<", Op::Lt),
            (">", Op::Gt),
        ] {
            if self.eat_sym(s) {
                return Ok(Expr::Bin(op, Box::new(e), Box::new(self.sum()?)));
            }
        }
        Ok(e)
    }

    fn sum(&mut self) -> Result<Expr, String> {
        let mut e = self.product()?;
        loop {
            let op = if self.eat_sym("+") {
                Op::Add
            } else if self.eat_sym("-") {
                Op::Sub
            } else {
                return Ok(e);
            };
            e = Expr::Bin(op, Box::new(e), Box::new(self.product()?));
        }
    }

    fn product(&mut self) -> Result<Expr, String> {
        let mut e = self.unary()?;
        loop {
            let op = if self.eat_sym("*") {
                Op::Mul
            } else if self.eat_sym("/") {
                Op::Div
            } else {
                return Ok(e);
            };
            e = Expr::Bin(op, Box::new(e), Box::new(self.unary()?));
        }
    }

    fn unary(&mut self) -> Result<Expr, String> {
        if self.eat_sym("!") || self.eat_word("not") {
            return Ok(Expr::Not(Box::new(self.unary()?)));
        }
        if self.eat_sym("-") {
            return Ok(Expr::Neg(Box::new(self.unary()?)));
        }
        self.primary()
    }

    /// `(dx,dy)` if the tokens from here are `( [-]int , [-]int )`.
    fn cell_ref(&mut self) -> Option<(i32, i32)> {
        let t = &self.toks[self.at..];
        let mut k = 1;
        let int = |k: &mut usize| -> Option<i32> {
            let neg = t.get(*k) == Some(&Tok::Sym("-"));
            if neg {
                *k += 1;
            }
            match t.get(*k) {
                Some(Tok::Num(n)) if n.fract() == 0.0 && n.abs() < 1e6 => {
                    *k += 1;
                    Some(if neg { -(*n as i32) } else { *n as i32 })
                }
                _ => None,
            }
        };
        if t.first() != Some(&Tok::Sym("(")) {
            return None;
        }
        let dx = int(&mut k)?;
        if t.get(k) != Some(&Tok::Sym(",")) {
            return None;
        }
        k += 1;
        let dy = int(&mut k)?;
        if t.get(k) != Some(&Tok::Sym(")")) {
            return None;
        }
        self.at += k + 1;
        Some((dx, dy))
    }

    fn primary(&mut self) -> Result<Expr, String> {
        if let Some((dx, dy)) = self.cell_ref() {
            return self.nb.index_of(dx, dy).map(Expr::Cell).ok_or_else(|| {
                format!(
                    "cell ({dx},{dy}) is outside the neighbourhood (radius {})",
                    self.nb.radius()
                )
            });
        }
        if self.eat_sym("(") {
            let e = self.or()?;
            self.expect(")")?;
            return Ok(e);
        }
        match self.peek().cloned() {
            Some(Tok::Num(n)) => {
                self.at += 1;
                Ok(Expr::Num(n))
            }
            Some(Tok::Ident(w)) => {
                self.at += 1;
                match w.as_str() {
                    "true" => Ok(Expr::Num(1.0)),
                    "false" => Ok(Expr::Num(0.0)),
                    "random" => Ok(Expr::Random),
                    "input" => Ok(Expr::Input),
                    "time" => Ok(Expr::Time),
                    "count" => {
                        self.expect("(")?;
                        let e = self.or()?;
                        self.expect(")")?;
                        Ok(Expr::Count(Box::new(e)))
                    }
                    other => Err(format!("unknown name '{other}'")),
                }
            }
            _ => Err(format!("expected a value at {}", self.where_())),
        }
    }
}

fn parse(text: &str, nb: &Neighbourhood) -> Result<Expr, String> {
    let mut p = Parser {
        toks: tokenize(text)?,
        at: 0,
        nb,
    };
    let e = p.or()?;
    if p.at != p.toks.len() {
        return Err(format!("unexpected {} after the expression", p.where_()));
    }
    Ok(e)
}

fn truth(b: bool) -> f64 {
    if b {
        1.0
    } else {
        0.0
    }
}

fn eval(e: &Expr, n: &Neighbours<'_>, ctx: &RuleCtx) -> f64 {
    match e {
        Expr::Num(v) => *v,
        Expr::Cell(k) => n.member(*k) as f64,
        Expr::Count(v) => {
            let v = eval(v, n, ctx);
            if v.fract() != 0.0 || !(0.0..=CellState::MAX as f64).contains(&v) {
                return 0.0;
            }
            n.count(v as CellState) as f64
        }
        Expr::Random => ctx.uniform([
            0x7461_626c,
            coord_key(ctx.x, ctx.y),
            ctx.evaluations as u64,
            0,
        ]),
        Expr::Input => ctx.input.map_or(-1.0, |(_, v)| v as f64),
        Expr::Time => ctx.time,
        Expr::Not(a) => truth(eval(a, n, ctx) == 0.0),
        Expr::Neg(a) => -eval(a, n, ctx),
        Expr::Bin(op, a, b) => {
            let x = eval(a, n, ctx);
            // Short-circuit, so that `and` / `or` cost what they read.
            match op {
                Op::And => return truth(x != 0.0 && eval(b, n, ctx) != 0.0),
                Op::Or => return truth(x != 0.0 || eval(b, n, ctx) != 0.0),
                _ => {}
            }
            let y = eval(b, n, ctx);
            match op {
                Op::Add => x + y,
                Op::Sub => x - y,
                Op::Mul => x * y,
                Op::Div => x / y,
                Op::Eq => truth(x == y),
                Op::Ne => truth(x != y),
                Op::Lt => truth(x < y),
                Op::Le => truth(x <= y),
                Op::Gt => truth(x > y),
                Op::Ge => truth(x >= y),
                Op::And | Op::Or => unreachable!("handled above"),
            }
        }
    }
}

/// One row as written: the result (a state or an expression), the delay, the condition.
#[derive(Debug, Clone)]
pub struct RowText {
    pub result: String,
    pub delay: f64,
    pub condition: String,
}

#[derive(Debug, Clone)]
struct Row {
    result: Expr,
    delay: f64,
    condition: Expr,
}

/// A local rule given as a table of rows.
#[derive(Debug, Clone)]
pub struct RuleTable {
    nb: Neighbourhood,
    states: usize,
    rows: Vec<Row>,
}

/// A table row that cannot be used: which row, which field, why.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TableError {
    pub row: usize,
    pub field: &'static str,
    pub reason: String,
}

impl RuleTable {
    /// Parses every row against the neighbourhood; states must lie in `0..states`.
    pub fn new(nb: Neighbourhood, states: usize, rows: &[RowText]) -> Result<Self, TableError> {
        let mut out = Vec::new();
        for (i, r) in rows.iter().enumerate() {
            let err = |field, reason| TableError {
                row: i,
                field,
                reason,
            };
            let result = parse(&r.result, &nb).map_err(|e| err("result", e))?;
            if let Expr::Num(v) = result {
                if v.fract() != 0.0 || v < 0.0 || v >= states as f64 {
                    return Err(err(
                        "result",
                        format!("state {v} is out of range: states are 0..{}", states - 1),
                    ));
                }
            }
            if !(r.delay.is_finite() && r.delay >= 0.0) {
                return Err(err(
                    "delay",
                    format!("{} is not a finite delay >= 0", r.delay),
                ));
            }
            let condition = parse(&r.condition, &nb).map_err(|e| err("condition", e))?;
            out.push(Row {
                result,
                delay: r.delay,
                condition,
            });
        }
        Ok(RuleTable {
            nb,
            states,
            rows: out,
        })
    }
}

impl LocalRule for RuleTable {
    fn neighbourhood(&self) -> Neighbourhood {
        self.nb.clone()
    }

    fn state_count(&self) -> usize {
        self.states
    }

    fn local(&self, n: &Neighbours<'_>, ctx: &RuleCtx) -> (CellState, f64) {
        for row in &self.rows {
            if eval(&row.condition, n, ctx) != 0.0 {
                let v = eval(&row.result, n, ctx);
                // A computed result out of range is reported by the space (as a bad state).
                let s = if v.fract() == 0.0 && (0.0..=CellState::MAX as f64).contains(&v) {
                    v as CellState
                } else {
                    CellState::MAX
                };
                return (s, row.delay);
            }
        }
        (n.own(), 0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(result: &str, condition: &str) -> RowText {
        RowText {
            result: result.into(),
            delay: 1.0,
            condition: condition.into(),
        }
    }

    #[test]
    fn rows_that_read_outside_the_neighbourhood_or_give_bad_states_are_refused() {
        let nb = Neighbourhood::von_neumann(1).unwrap();
        let e = RuleTable::new(nb.clone(), 2, &[row("1", "(1,1) == 1")]).unwrap_err();
        assert_eq!((e.row, e.field), (0, "condition"));
        assert!(e.reason.contains("(1,1) is outside"), "{}", e.reason);
        let e = RuleTable::new(nb.clone(), 2, &[row("1", "true"), row("2", "true")]).unwrap_err();
        assert_eq!((e.row, e.field), (1, "result"));
        let e = RuleTable::new(nb.clone(), 2, &[row("1", "(0,0) = 1")]).unwrap_err();
        assert!(e.reason.contains("'=='"), "{}", e.reason);
        assert!(
            RuleTable::new(nb, 2, &[row("(0,0)", "count(1) >= 2 and not (0,-1) == 0")]).is_ok()
        );
    }
}
