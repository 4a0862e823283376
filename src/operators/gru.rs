//! The paper's recurrent baseline: a stacked GRU reading the record one step at a time (plus the 6 ICs
//! repeated at every step in the varying-IC form) and a dense layer mapping the hidden state to the response.
use tch::nn::{self, RNN};
use tch::Tensor;

use super::spec::GruSpec;
use super::{stack_outputs, Inputs, NeuralOperator, OperatorError, Result};

pub struct Gru {
    gru: nn::GRU,
    head: nn::Linear,
}

impl Gru {
    pub fn new(root: &nn::Path, spec: &GruSpec) -> Result<Gru> {
        if spec.hidden == 0 || spec.layers == 0 {
            return Err(OperatorError::InvalidSpec(
                "gru: hidden and layers must be positive".into(),
            ));
        }
        let input = if spec.io.initial_conditions { 7 } else { 1 };
        let cfg = nn::RNNConfig {
            num_layers: spec.layers as i64,
            batch_first: true,
            ..Default::default()
        };
        let gru = nn::gru(root / "gru", input, spec.hidden as i64, cfg);
        let head = nn::linear(
            root / "head",
            spec.hidden as i64,
            spec.io.outputs as i64,
            Default::default(),
        );
        Ok(Gru { gru, head })
    }
}

impl NeuralOperator for Gru {
    fn forward(&self, inputs: &Inputs, _train: bool) -> Tensor {
        let (b, nt) = inputs.eta.size2().expect("eta is [batch, nt]");
        let mut x = inputs.eta.unsqueeze(2);
        if let Some(ic) = inputs.ic {
            x = Tensor::cat(&[x, ic.unsqueeze(1).expand([b, nt, 6], false)], 2);
        }
        let (out, _) = self.gru.seq(&x);
        stack_outputs(&out.apply(&self.head))
    }
}
