//! The text encoder of the semantic branch: all-MiniLM-L6-v2 (a 6-layer BERT, 384 channels) through
//! candle-transformers' BERT and the `tokenizers` crate, frozen. Token features F_t feed eq. 2; the
//! sentence embedding (the mask-weighted mean of the tokens, L2-normalised, as sentence-transformers
//! computes it) serves the cascaded baseline and the tests.

use std::path::Path;

use candle_core::{DType, Device, Tensor, D};
use candle_nn::VarBuilder;
use candle_transformers::models::bert::{BertModel, Config as BertConfig};
use tokenizers::{PaddingParams, PaddingStrategy, Tokenizer, TruncationParams};

use crate::assets::require;
use crate::error::{Error, Result};

/// Tokens per instruction at most (the model was trained with 128; the tokenizer truncates).
pub const MAX_TOKENS: usize = 128;
/// Width of the token features.
pub const TEXT_CHANNELS: usize = 384;

/// The smallest norm a mean of token features is divided by (an all-zero mean stays zero).
const MIN_SENTENCE_NORM: f64 = 1e-12;

/// The sentence embedding of one instruction's token features `[T, 384]` (every row a real token,
/// as one encoded sentence has): their mean, L2-normalised, `[1, 384]`. [`TextFeatures::sentence`]
/// holds the same for a batch, with the padding masked out.
pub fn sentence_of(tokens: &Tensor) -> candle_core::Result<Tensor> {
    let mean = tokens.mean_keepdim(0)?;
    let norm = mean
        .sqr()?
        .sum_keepdim(1)?
        .sqrt()?
        .clamp(MIN_SENTENCE_NORM, f64::MAX)?;
    mean.broadcast_div(&norm)
}

/// Encoded instructions. `B` instructions, `T` tokens (the longest in the batch, with [CLS] / [SEP]).
#[derive(Debug, Clone)]
pub struct TextFeatures {
    /// Token features F_t, `[B, T, 384]`.
    pub tokens: Tensor,
    /// 1 for a real token, 0 for padding, `[B, T]` f32.
    pub mask: Tensor,
    /// Sentence embeddings, unit length, `[B, 384]`.
    pub sentence: Tensor,
}

/// all-MiniLM-L6-v2 with its tokenizer.
pub struct TextEncoder {
    bert: BertModel,
    tokenizer: Tokenizer,
    device: Device,
}

fn corrupt(path: &Path, reason: impl ToString) -> Error {
    Error::CorruptModel {
        path: path.to_owned(),
        reason: reason.to_string(),
    }
}

impl TextEncoder {
    /// Loads a sentence-transformers folder (`config.json`, `model.safetensors`, `tokenizer.json`).
    pub fn load(dir: &Path, device: &Device) -> Result<Self> {
        const WHAT: &str = "text encoder (all-MiniLM-L6-v2)";
        let config_path = require(WHAT, dir, "config.json")?;
        let weights = require(WHAT, dir, "model.safetensors")?;
        let tok_path = require(WHAT, dir, "tokenizer.json")?;
        let text = std::fs::read_to_string(&config_path).map_err(|e| corrupt(&config_path, e))?;
        let config: BertConfig =
            serde_json::from_str(&text).map_err(|e| corrupt(&config_path, e))?;
        // SAFETY of the memory map: the file is only read, and not expected to change while loaded.
        let vb = unsafe { VarBuilder::from_mmaped_safetensors(&[&weights], DType::F32, device) }
            .map_err(|e| corrupt(&weights, e))?;
        let bert = BertModel::load(vb, &config).map_err(|e| corrupt(&weights, e))?;
        let mut tokenizer = Tokenizer::from_file(&tok_path).map_err(|e| corrupt(&tok_path, e))?;
        // The file pads every input to 128 tokens; pad to the longest of the batch instead.
        tokenizer.with_padding(Some(PaddingParams {
            strategy: PaddingStrategy::BatchLongest,
            ..PaddingParams::default()
        }));
        tokenizer
            .with_truncation(Some(TruncationParams {
                max_length: MAX_TOKENS,
                ..TruncationParams::default()
            }))
            .map_err(|e| corrupt(&tok_path, e))?;
        Ok(Self {
            bert,
            tokenizer,
            device: device.clone(),
        })
    }

    /// The token ids of one instruction, with [CLS] and [SEP].
    pub fn token_ids(&self, text: &str) -> Result<Vec<u32>> {
        let enc = self
            .tokenizer
            .encode(text, true)
            .map_err(|e| bad(text, e))?;
        Ok(enc.get_ids().to_vec())
    }

    /// The words of `text` that the vocabulary cannot spell even from word pieces (they become
    /// `[UNK]` and carry no meaning).
    pub fn unknown_words(&self, text: &str) -> Result<Vec<String>> {
        let enc = self
            .tokenizer
            .encode(text, false)
            .map_err(|e| bad(text, e))?;
        let mut words: Vec<String> = enc
            .get_tokens()
            .iter()
            .zip(enc.get_offsets())
            .filter(|(t, _)| t.as_str() == "[UNK]")
            .map(|(_, &(a, b))| text[a..b].to_string())
            .collect();
        words.dedup();
        Ok(words)
    }

    /// Encodes a batch of instructions. Empty (or blank) instructions are an error.
    pub fn encode(&self, texts: &[&str]) -> Result<TextFeatures> {
        if texts.is_empty() {
            return Err(bad("", "no instructions to encode"));
        }
        if let Some(t) = texts.iter().find(|t| t.trim().is_empty()) {
            return Err(bad(t, "the instruction is empty"));
        }
        let encs = self
            .tokenizer
            .encode_batch(texts.to_vec(), true)
            .map_err(|e| bad(texts[0], e))?;
        let (b, t) = (encs.len(), encs[0].len());
        let flat = |f: &dyn Fn(&tokenizers::Encoding) -> &[u32]| -> Vec<u32> {
            encs.iter().flat_map(|e| f(e).iter().copied()).collect()
        };
        let ids = Tensor::from_vec(flat(&|e| e.get_ids()), (b, t), &self.device)?;
        let types = Tensor::from_vec(flat(&|e| e.get_type_ids()), (b, t), &self.device)?;
        let mask_u = Tensor::from_vec(flat(&|e| e.get_attention_mask()), (b, t), &self.device)?;
        let tokens = self.bert.forward(&ids, &types, Some(&mask_u))?;
        let mask = mask_u.to_dtype(DType::F32)?;
        let summed = tokens.broadcast_mul(&mask.unsqueeze(2)?)?.sum(1)?;
        let mean = summed.broadcast_div(&mask.sum_keepdim(1)?)?;
        let norm = mean
            .sqr()?
            .sum_keepdim(D::Minus1)?
            .sqrt()?
            .clamp(MIN_SENTENCE_NORM, f64::MAX)?;
        Ok(TextFeatures {
            tokens,
            mask,
            sentence: mean.broadcast_div(&norm)?,
        })
    }
}

fn bad(text: &str, reason: impl ToString) -> Error {
    Error::BadInstruction {
        text: text.to_string(),
        reason: reason.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sentence_is_the_unit_mean_of_its_tokens() {
        let dev = Device::Cpu;
        let tokens = Tensor::new(&[[3f32, 0.0], [1.0, 4.0]], &dev).unwrap();
        let s: Vec<Vec<f32>> = sentence_of(&tokens).unwrap().to_vec2().unwrap();
        // The mean (2, 2) over its norm.
        let h = std::f32::consts::FRAC_1_SQRT_2;
        assert!(
            (s[0][0] - h).abs() < 1e-6 && (s[0][1] - h).abs() < 1e-6,
            "{s:?}"
        );
        // An all-zero mean stays zero instead of dividing by zero.
        let zero = sentence_of(&Tensor::zeros((2, 2), DType::F32, &dev).unwrap()).unwrap();
        assert_eq!(zero.to_vec2::<f32>().unwrap(), vec![vec![0.0, 0.0]]);
    }
}
