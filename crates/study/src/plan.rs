//! What the study trains: the networks of the thesis's tables and the free-run-trained ones
//! beside them, each trial a job of its own so that jobs run in parallel and every result
//! depends only on its own seed.

use sysid_core::narx::{FreeRunStart, TrainMode, TrainSettings};
use sysid_core::optim::Damping;
use sysid_core::StructureKind;

/// One network configuration of the study.
#[derive(Debug, Clone, Copy)]
pub struct Spec {
    /// Short name used in file names and results.json.
    pub id: &'static str,
    /// Name in the tables: structure, hidden units / input + output delays, and (FR) when
    /// trained on the free-run simulation error.
    pub label: &'static str,
    pub kind: StructureKind,
    pub hidden: usize,
    pub input_delays: usize,
    pub output_delays: usize,
    pub mode: TrainMode,
}

impl Spec {
    const fn new(
        id: &'static str,
        label: &'static str,
        kind: StructureKind,
        (hidden, input_delays, output_delays): (usize, usize, usize),
        mode: TrainMode,
    ) -> Spec {
        Spec {
            id,
            label,
            kind,
            hidden,
            input_delays,
            output_delays,
            mode,
        }
    }

    /// The thesis's settings (one tanh hidden layer, linear output, trainlm, 200 epochs) for
    /// trial `trial`; free-run specs train on the simulation error from a linear start with
    /// diagonal damping, as issue 4 found they must.
    pub fn settings(
        &self,
        epochs: usize,
        seed: u64,
        trial: usize,
        rest_start: bool,
    ) -> TrainSettings {
        let mut s = TrainSettings::thesis(
            self.kind,
            self.hidden,
            (0..=self.input_delays).collect(),
            (1..=self.output_delays).collect(),
        );
        s.stop.epochs = epochs;
        s.seed = seed.wrapping_add(trial as u64);
        s.mode = self.mode;
        if self.mode == TrainMode::FreeRun {
            s.start = FreeRunStart::Auto;
            s.rest_start = rest_start;
            if let sysid_core::optim::Algorithm::Lm(lm) = &mut s.algorithm {
                lm.damping = Damping::Diagonal;
            }
        }
        s
    }
}

use StructureKind::{Ff, Ftdnn, Narx, NarxSp};
use TrainMode::{FreeRun, OneStep};

/// Table 4.3's seven structures, then the free-run-trained NARX of the final size.
pub const STRUCTURES: [Spec; 8] = [
    Spec::new("ff5", "FF 5", Ff, (5, 0, 0), OneStep),
    Spec::new("ftdnn5", "FTDNN 5/5", Ftdnn, (5, 5, 0), OneStep),
    Spec::new("narx5", "NARX 5/5+5 (FR)", Narx, (5, 5, 5), FreeRun),
    Spec::new("narxsp5", "NARX-SP 5/5+5", NarxSp, (5, 5, 5), OneStep),
    Spec::new("narxsp3", "NARX-SP 3/5+5", NarxSp, (3, 5, 5), OneStep),
    Spec::new("narxsp2_55", "NARX-SP 2/5+5", NarxSp, (2, 5, 5), OneStep),
    NARX_SP_FINAL,
    NARX_FINAL_FREE_RUN,
];

/// The thesis's final network (Tables 4.4, 4.5 and 5.1).
pub const NARX_SP_FINAL: Spec = Spec::new("narxsp2", "NARX-SP 2/2+2", NarxSp, (2, 2, 2), OneStep);

/// The same network trained on the simulation error (issue 4).
pub const NARX_FINAL_FREE_RUN: Spec =
    Spec::new("narx2", "NARX 2/2+2 (FR)", Narx, (2, 2, 2), FreeRun);

/// The best free-run model of issue 4's protocols, for the generalisation study.
pub const NARX_BEST_FREE_RUN: Spec = STRUCTURES[2];
