"""Reference embedding for the text encoder's test: all-MiniLM-L6-v2 evaluated in float64 numpy,
written from the BERT definition (no torch, no transformers), on a sentence whose words are all whole
vocabulary entries. Prints the token ids and the first components of the unit sentence embedding.

    python3 scripts/reference/minilm_reference.py ~/.cache/mmgrasp/models/all-MiniLM-L6-v2
"""
import json, math, pathlib, struct, sys
import numpy as np

SENTENCE = "pick up the red mug on the left"

def load_safetensors(path):
    raw = pathlib.Path(path).read_bytes()
    (n,) = struct.unpack("<Q", raw[:8])
    header = json.loads(raw[8 : 8 + n])
    out = {}
    for name, meta in header.items():
        if name == "__metadata__" or meta["dtype"] != "F32":
            continue  # position_ids (I64) is not needed
        a, b = meta["data_offsets"]
        out[name] = np.frombuffer(raw[8 + n + a : 8 + n + b], dtype="<f4").reshape(meta["shape"]).astype(np.float64)
    return out

def layer_norm(x, g, b, eps=1e-12):
    m = x.mean(-1, keepdims=True)
    v = ((x - m) ** 2).mean(-1, keepdims=True)
    return (x - m) / np.sqrt(v + eps) * g + b

def gelu(x):  # the exact (erf) GELU of BERT's "gelu"
    return 0.5 * x * (1.0 + np.vectorize(math.erf)(x / math.sqrt(2.0)))

def main(model_dir):
    d = pathlib.Path(model_dir)
    cfg = json.loads((d / "config.json").read_text())
    vocab = {w: i for i, w in enumerate((d / "vocab.txt").read_text().splitlines())}
    ids = [vocab["[CLS]"]] + [vocab[w] for w in SENTENCE.split()] + [vocab["[SEP]"]]
    w = load_safetensors(d / "model.safetensors")
    p = "embeddings."
    t = len(ids)
    x = w[p + "word_embeddings.weight"][ids] + w[p + "position_embeddings.weight"][:t] + w[p + "token_type_embeddings.weight"][0]
    x = layer_norm(x, w[p + "LayerNorm.weight"], w[p + "LayerNorm.bias"])
    h = cfg["num_attention_heads"]
    dh = cfg["hidden_size"] // h
    for l in range(cfg["num_hidden_layers"]):
        q = f"encoder.layer.{l}."
        lin = lambda name, v: v @ w[q + name + ".weight"].T + w[q + name + ".bias"]
        Q, K, V = (lin(f"attention.self.{n}", x).reshape(t, h, dh).transpose(1, 0, 2) for n in ("query", "key", "value"))
        s = Q @ K.transpose(0, 2, 1) / math.sqrt(dh)
        s = np.exp(s - s.max(-1, keepdims=True))
        s /= s.sum(-1, keepdims=True)
        ctx = (s @ V).transpose(1, 0, 2).reshape(t, h * dh)
        x = layer_norm(lin("attention.output.dense", ctx) + x, w[q + "attention.output.LayerNorm.weight"], w[q + "attention.output.LayerNorm.bias"])
        y = lin("output.dense", gelu(lin("intermediate.dense", x)))
        x = layer_norm(y + x, w[q + "output.LayerNorm.weight"], w[q + "output.LayerNorm.bias"])
    e = x.mean(0)
    e /= np.linalg.norm(e)
    print("ids", ids)
    print("embedding[:8]", [round(float(v), 7) for v in e[:8]])
    print("token0[:4]", [round(float(v), 6) for v in x[0, :4]])

if __name__ == "__main__":
    main(sys.argv[1])
