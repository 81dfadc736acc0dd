//! The equations' language in C: an expression parsed as `exmex` parses it and written
//! fully parenthesised, so that C evaluates the same operations in the same order.
//!
//! exmex's rules, which differ from C's and from the usual ones: `-` binds tighter than
//! `+` (`a + b - c` is `a + (b - c)`) and `/` tighter than `*` (`a * b / c` is
//! `a * (b / c)`); `^` is left-associative and looser than a unary minus (`-x^2` is
//! `(-x)^2`); a function applies to the operand right after it (`sin x^2` is `(sin x)^2`).

use std::iter::Peekable;
use std::str::Chars;

/// Binary operators by exmex's priority, loosest first.
const BINARY: [(char, u8); 5] = [('+', 0), ('-', 1), ('*', 2), ('/', 3), ('^', 4)];

/// Unary functions exmex can differentiate, and their C names (all in C99's math.h).
const FUNCTIONS: [(&str, &str); 21] = [
    ("sqrt", "sqrt"),
    ("ln", "log"),
    ("log", "log"),
    ("log10", "log10"),
    ("log2", "log2"),
    ("exp", "exp"),
    ("sin", "sin"),
    ("cos", "cos"),
    ("tan", "tan"),
    ("asin", "asin"),
    ("acos", "acos"),
    ("atan", "atan"),
    ("sinh", "sinh"),
    ("cosh", "cosh"),
    ("tanh", "tanh"),
    ("asinh", "asinh"),
    ("acosh", "acosh"),
    ("atanh", "atanh"),
    ("cbrt", "cbrt"),
    ("abs", "fabs"),
    ("signum", "signum"),
];

/// exmex's constants.
const CONSTANTS: [(&str, f64); 6] = [
    ("PI", std::f64::consts::PI),
    ("π", std::f64::consts::PI),
    ("TAU", std::f64::consts::TAU),
    ("τ", std::f64::consts::TAU),
    ("E", std::f64::consts::E),
    ("e", std::f64::consts::E),
];

/// `text` as a C expression: names through `name` (a state, an input, a parameter's
/// value), numbers through `num` (the literal that reads back bit for bit).
pub(super) fn to_c(
    text: &str,
    name: &dyn Fn(&str) -> Option<String>,
    num: &dyn Fn(f64) -> String,
) -> Result<String, String> {
    let mut p = Parser {
        chars: text.chars().peekable(),
        name,
        num,
    };
    let c = p.binary(0)?;
    p.skip_space();
    match p.chars.next() {
        None => Ok(c),
        Some(ch) => Err(format!("`{text}`: unexpected `{ch}`")),
    }
}

struct Parser<'a> {
    chars: Peekable<Chars<'a>>,
    name: &'a dyn Fn(&str) -> Option<String>,
    num: &'a dyn Fn(f64) -> String,
}

impl Parser<'_> {
    fn skip_space(&mut self) {
        while self.chars.peek().is_some_and(|c| c.is_whitespace()) {
            self.chars.next();
        }
    }

    /// Operands joined by operators of priority `min` or tighter, left to right.
    fn binary(&mut self, min: u8) -> Result<String, String> {
        let mut left = self.unary()?;
        loop {
            self.skip_space();
            let Some(&(op, prio)) = self
                .chars
                .peek()
                .and_then(|c| BINARY.iter().find(|(o, _)| o == c))
            else {
                return Ok(left);
            };
            if prio < min {
                return Ok(left);
            }
            self.chars.next();
            let right = self.binary(prio + 1)?;
            left = if op == '^' {
                format!("pow({left}, {right})")
            } else {
                format!("({left} {op} {right})")
            };
        }
    }

    /// A signed operand, a function of an operand, or a primary.
    fn unary(&mut self) -> Result<String, String> {
        self.skip_space();
        match self.chars.peek() {
            Some('-') => {
                self.chars.next();
                Ok(format!("(-{})", self.unary()?))
            }
            Some('+') => {
                self.chars.next();
                self.unary()
            }
            Some('(') => {
                self.chars.next();
                let inner = self.binary(0)?;
                self.skip_space();
                match self.chars.next() {
                    Some(')') => Ok(inner),
                    _ => Err("a `(` is not closed".into()),
                }
            }
            Some(c) if c.is_ascii_digit() || *c == '.' => {
                let mut text = String::new();
                while let Some(&c) = self
                    .chars
                    .peek()
                    .filter(|c| c.is_ascii_digit() || **c == '.')
                {
                    text.push(c);
                    self.chars.next();
                }
                let v: f64 = text
                    .parse()
                    .map_err(|_| format!("`{text}` is not a number"))?;
                Ok((self.num)(v))
            }
            Some(_) => {
                let mut word = String::new();
                while let Some(&c) = self
                    .chars
                    .peek()
                    .filter(|c| c.is_alphanumeric() || **c == '_')
                {
                    word.push(c);
                    self.chars.next();
                }
                if word.is_empty() {
                    return Err(format!(
                        "unexpected `{}`",
                        self.chars.peek().copied().unwrap_or(' ')
                    ));
                }
                if let Some((_, c)) = FUNCTIONS.iter().find(|(f, _)| *f == word) {
                    let arg = self.unary()?;
                    return Ok(format!("{c}({arg})"));
                }
                if let Some((_, v)) = CONSTANTS.iter().find(|(k, _)| *k == word) {
                    return Ok((self.num)(*v));
                }
                (self.name)(&word).ok_or_else(|| format!("`{word}` is not declared"))
            }
            None => Err("an operand is missing".into()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn c(text: &str) -> String {
        to_c(text, &|n| Some(n.to_string()), &|v| format!("{v:?}")).unwrap()
    }

    #[test]
    fn precedence_is_exmex_s() {
        assert_eq!(c("a + b - c"), "(a + (b - c))");
        assert_eq!(c("a - b + c"), "((a - b) + c)");
        assert_eq!(c("a * b / c"), "(a * (b / c))");
        assert_eq!(c("a / b * c"), "((a / b) * c)");
        assert_eq!(c("a^b^2"), "pow(pow(a, b), 2.0)");
        assert_eq!(c("-x^2"), "pow((-x), 2.0)");
        assert_eq!(c("sin(x)^2 + sqrt x"), "(pow(sin(x), 2.0) + sqrt(x))");
        assert_eq!(c("2*PI"), format!("(2.0 * {:?})", std::f64::consts::PI));
        assert!(to_c("(a", &|n| Some(n.into()), &|v| v.to_string()).is_err());
    }
}
