//! Where a command's report goes: stdout, or a buffer while a workbench job runs the
//! command's code, so the page shows the same report the terminal would.

use std::cell::RefCell;

thread_local! {
    static CAPTURED: RefCell<Option<String>> = const { RefCell::new(None) };
}

/// Writes one line of a command's report: to the capture buffer of this thread if one is
/// open, else to stdout (a closed pipe is not an error worth a panic).
pub fn line(text: std::fmt::Arguments) {
    text_of(format_args!("{text}\n"));
}

/// Writes text of a command's report, as [`line()`] without the line end.
pub fn text(text: std::fmt::Arguments) {
    text_of(text);
}

fn text_of(text: std::fmt::Arguments) {
    let captured = CAPTURED.with(|c| {
        c.borrow_mut().as_mut().map(|buffer| {
            use std::fmt::Write as _;
            let _ = buffer.write_fmt(text);
        })
    });
    if captured.is_none() {
        use std::io::Write as _;
        let _ = std::io::stdout().write_fmt(text);
    }
}

/// Runs `f` with this thread's report lines captured; the result and the lines.
pub fn capture<R>(f: impl FnOnce() -> R) -> (R, String) {
    let previous = CAPTURED.with(|c| c.borrow_mut().replace(String::new()));
    let result = f();
    let text = CAPTURED.with(|c| std::mem::replace(&mut *c.borrow_mut(), previous));
    (result, text.unwrap_or_default())
}
