//! `horton top`'s keys, pure: e = e-stop at once, a = arm after a y/n
//! confirmation, d = disarm, q (or Esc, Ctrl-C) = quit.

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Action {
    Estop,
    Arm,
    Disarm,
    Quit,
}

/// A key as `horton top` sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Key {
    Char(char),
    Esc,
    CtrlC,
}

#[derive(Debug, Default)]
pub struct Keys {
    confirming_arm: bool,
}

impl Keys {
    /// What `key` asks for. An e-stop never waits for anything, not even
    /// for a pending arm question (it cancels it).
    pub fn on_key(&mut self, key: Key) -> Option<Action> {
        let confirming = std::mem::take(&mut self.confirming_arm);
        match key {
            Key::Char('e' | 'E') => Some(Action::Estop),
            Key::CtrlC | Key::Esc if confirming => None,
            Key::CtrlC | Key::Esc => Some(Action::Quit),
            Key::Char('y' | 'Y') if confirming => Some(Action::Arm),
            // Any other key answers "no".
            _ if confirming => None,
            Key::Char('a' | 'A') => {
                self.confirming_arm = true;
                None
            }
            Key::Char('d' | 'D') => Some(Action::Disarm),
            Key::Char('q' | 'Q') => Some(Action::Quit),
            Key::Char(_) => None,
        }
    }

    /// The question on screen, if one is pending.
    pub fn prompt(&self) -> Option<&'static str> {
        self.confirming_arm
            .then_some("arm: the supervisor will pass the controller's duties. Arm? (y/n)")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn e_stops_at_once_even_while_arm_asks() {
        let mut k = Keys::default();
        assert_eq!(k.on_key(Key::Char('e')), Some(Action::Estop));
        assert_eq!(k.on_key(Key::Char('a')), None);
        assert!(k.prompt().is_some());
        assert_eq!(k.on_key(Key::Char('e')), Some(Action::Estop));
        assert!(k.prompt().is_none(), "the e-stop cancels the question");
        assert_eq!(k.on_key(Key::Char('y')), None, "a late y arms nothing");
    }

    #[test]
    fn arm_needs_a_yes() {
        let mut k = Keys::default();
        assert_eq!(k.on_key(Key::Char('a')), None);
        assert_eq!(k.on_key(Key::Char('y')), Some(Action::Arm));
        assert!(k.prompt().is_none());
        for no in [
            Key::Char('n'),
            Key::Char('q'),
            Key::Char('d'),
            Key::Esc,
            Key::CtrlC,
        ] {
            assert_eq!(k.on_key(Key::Char('a')), None);
            assert_eq!(k.on_key(no), None, "{no:?} answers no");
            assert!(k.prompt().is_none());
        }
    }

    #[test]
    fn disarm_and_quit() {
        let mut k = Keys::default();
        assert_eq!(k.on_key(Key::Char('d')), Some(Action::Disarm));
        assert_eq!(k.on_key(Key::Char('x')), None);
        assert_eq!(k.on_key(Key::Char('q')), Some(Action::Quit));
        assert_eq!(k.on_key(Key::Esc), Some(Action::Quit));
        assert_eq!(k.on_key(Key::CtrlC), Some(Action::Quit));
    }
}
