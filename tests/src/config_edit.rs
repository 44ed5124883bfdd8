//! Edits of a config's text for a test, each of which must match: a test
//! whose edit silently did nothing would test the default config instead.

/// `text` with the first `from` replaced by `to`; panics naming `from`
/// when the text does not contain it.
pub fn replace_once(text: &str, from: &str, to: &str) -> String {
    assert!(
        text.contains(from),
        "the config edit found no `{from}` to replace with `{to}`"
    );
    text.replacen(from, to, 1)
}
