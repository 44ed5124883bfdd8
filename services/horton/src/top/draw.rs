//! Drawing `horton top`'s view model with ratatui. Every number comes
//! formatted from `model.rs`; this file only lays it out.

use super::model::{ArmWord, View};
use ratatui::Frame;
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Modifier, Style};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Borders, Cell, Paragraph, Row, Table};

/// Width of the temperature bar in the wire table, in cells.
const BAR_CELLS: usize = 20;

fn bar(ratio: f64) -> String {
    let filled = ((ratio.clamp(0.0, 1.0) * BAR_CELLS as f64).round()) as usize;
    format!("{}{}", "#".repeat(filled), ".".repeat(BAR_CELLS - filled))
}

fn arm_style(arm: &ArmWord) -> Style {
    let color = match arm {
        ArmWord::Armed => Color::Green,
        ArmWord::Estop => Color::Red,
        ArmWord::Disarmed => Color::Yellow,
        ArmWord::Unknown => Color::Gray,
    };
    Style::default().fg(color).add_modifier(Modifier::BOLD)
}

fn header(frame: &mut Frame, area: Rect, view: &View) {
    let h = &view.header;
    let mut first = vec![
        Span::raw(format!("horton top | namespace {} | ", h.namespace)),
        Span::styled(h.arm.text(), arm_style(&h.arm)),
        Span::raw(format!(" | {} | {}", h.loop_rate, h.link)),
    ];
    if let Some(stale) = &h.stale {
        first.push(Span::styled(
            format!(" | STALE: {stale}"),
            Style::default().fg(Color::Red),
        ));
    }
    let lines = vec![
        Line::from(first),
        Line::from(format!("{} | all-wire faults: {}", h.latency, h.faults)),
    ];
    frame.render_widget(Paragraph::new(lines), area);
}

fn wires(frame: &mut Frame, area: Rect, view: &View) {
    let head = Row::new([
        "wire",
        "temp C",
        "of T_max",
        "u_max",
        "request",
        "duty",
        "limited",
        "fault",
        "trust",
        "residual C",
    ])
    .style(Style::default().add_modifier(Modifier::BOLD));
    let rows = view.wires.iter().map(|w| {
        let hot = Style::default().fg(if w.temp_ratio >= 0.97 {
            Color::Red
        } else if w.temp_ratio >= 0.9 {
            Color::Yellow
        } else {
            Color::Reset
        });
        Row::new([
            Cell::from(w.name),
            Cell::from(w.temp_c.clone()).style(hot),
            Cell::from(bar(w.temp_ratio)).style(hot),
            Cell::from(w.u_max.clone()),
            Cell::from(w.requested.clone()),
            Cell::from(w.duty.clone()),
            Cell::from(if w.limited { "LIMITED" } else { "" }),
            Cell::from(if w.fault { "ZEROED" } else { "" }).style(Style::default().fg(Color::Red)),
            Cell::from(w.trust),
            Cell::from(w.residual_c.clone()),
        ])
    });
    let widths = [
        Constraint::Length(5),
        Constraint::Length(8),
        Constraint::Length(BAR_CELLS as u16 + 1),
        Constraint::Length(6),
        Constraint::Length(8),
        Constraint::Length(6),
        Constraint::Length(8),
        Constraint::Length(7),
        Constraint::Length(11),
        Constraint::Length(10),
    ];
    let title = format!(" wires (T_max {} C) ", view.t_max);
    frame.render_widget(
        Table::new(rows, widths)
            .header(head)
            .block(Block::default().borders(Borders::ALL).title(title)),
        area,
    );
}

fn limbs(frame: &mut Frame, area: Rect, view: &View) {
    let head = Row::new(["limb", "angle deg", "setpoint", "error"])
        .style(Style::default().add_modifier(Modifier::BOLD));
    let rows = view.limbs.iter().map(|l| {
        Row::new([
            l.name.to_string(),
            l.angle_deg.clone(),
            l.setpoint_deg.clone(),
            l.error_deg.clone(),
        ])
    });
    let widths = [
        Constraint::Length(5),
        Constraint::Length(10),
        Constraint::Length(9),
        Constraint::Length(8),
    ];
    frame.render_widget(
        Table::new(rows, widths)
            .header(head)
            .block(Block::default().borders(Borders::ALL).title(" limbs ")),
        area,
    );
}

fn services(frame: &mut Frame, area: Rect, view: &View) {
    let block = Block::default().borders(Borders::ALL).title(" services ");
    match &view.services {
        Err(why) => frame.render_widget(Paragraph::new(why.as_str()).block(block), area),
        Ok(lines) => {
            let head = Row::new(["service", "state", "pid", "restarts", "uptime", "last exit"])
                .style(Style::default().add_modifier(Modifier::BOLD));
            let rows = lines.iter().map(|s| {
                let style = match s.state.as_str() {
                    "running" => Style::default(),
                    "failed" | "refused" => Style::default().fg(Color::Red),
                    _ => Style::default().fg(Color::Yellow),
                };
                Row::new([
                    s.name.clone(),
                    s.state.clone(),
                    s.pid.clone(),
                    s.restarts.to_string(),
                    s.uptime.clone(),
                    s.last_exit.clone(),
                ])
                .style(style)
            });
            let widths = [
                Constraint::Length(11),
                Constraint::Length(11),
                Constraint::Length(8),
                Constraint::Length(9),
                Constraint::Length(9),
                Constraint::Min(10),
            ];
            frame.render_widget(Table::new(rows, widths).header(head).block(block), area);
        }
    }
}

/// Draws the whole screen: header, wires, limbs beside services, keys.
pub fn draw(frame: &mut Frame, view: &View, prompt: Option<&str>, message: &str) {
    let [top, wire_area, lower, keys] = Layout::vertical([
        Constraint::Length(2),
        Constraint::Length(view.wires.len() as u16 + 3),
        Constraint::Min(9),
        Constraint::Length(2),
    ])
    .areas(frame.area());
    header(frame, top, view);
    wires(frame, wire_area, view);
    let [limb_area, service_area] =
        Layout::horizontal([Constraint::Length(36), Constraint::Min(40)]).areas(lower);
    limbs(frame, limb_area, view);
    services(frame, service_area, view);
    let help = match prompt {
        Some(question) => Line::from(Span::styled(
            question.to_string(),
            Style::default().fg(Color::Black).bg(Color::Yellow),
        )),
        None => Line::from("keys: e e-stop (at once) | a arm (asks y/n) | d disarm | q quit"),
    };
    frame.render_widget(
        Paragraph::new(vec![help, Line::from(message.to_string())]),
        keys,
    );
}
