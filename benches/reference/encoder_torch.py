"""PyTorch CPU reference of the axis-text encoder (the anchor of `scripts/bench.sh`): the same
all-MiniLM-L6-v2 files that `fpl` loads (.cache/minilm: config.json, tokenizer.json,
model.safetensors) through transformers' BertModel, padded to the longest text of a batch,
mean-pooled with the attention mask and L2-normalised, as core/src/axes/encoder.rs does.

    python encoder_torch.py --model .cache/minilm --texts FILE [--check ours.json] [--threads 1]

Prints one JSON line: embeddings/s (median, min, max over repeats), one-text latency, and with
--check the smallest cosine between our first embeddings and these.
"""

import argparse
import json
import resource
import time

import torch
from tokenizers import Tokenizer
from transformers import BertConfig, BertModel


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--model", required=True)
    p.add_argument("--texts", required=True)
    p.add_argument("--check")
    p.add_argument("--batch", type=int, default=32)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--threads", type=int, default=1)
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    torch.set_num_interop_threads(1)
    tok = Tokenizer.from_file(f"{args.model}/tokenizer.json")
    tok.no_truncation()
    tok.enable_padding()  # to the longest text of each batch, as ours
    cfg = BertConfig.from_json_file(f"{args.model}/config.json")
    model = BertModel.from_pretrained(args.model, config=cfg, add_pooling_layer=False).eval()
    lines = [l for l in open(args.texts).read().splitlines() if l.strip()]

    @torch.inference_mode()
    def embed(texts):
        enc = tok.encode_batch(texts)
        ids = torch.tensor([e.ids for e in enc])
        mask = torch.tensor([e.attention_mask for e in enc])
        hidden = model(input_ids=ids, attention_mask=mask, token_type_ids=torch.zeros_like(ids)).last_hidden_state
        m = mask.unsqueeze(2).float()
        mean = (hidden * m).sum(1) / m.sum(1)
        return torch.nn.functional.normalize(mean, dim=1)

    out = {}
    if args.check:
        ours = torch.tensor(json.load(open(args.check)))
        theirs = embed(lines[: len(ours)])
        out["min_cosine"] = float((ours * theirs).sum(1).min())
        out["ok"] = out["min_cosine"] > 0.9999
    embed(lines[: args.batch])
    rates = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        for i in range(0, len(lines), args.batch):
            embed(lines[i:i + args.batch])
        rates.append(len(lines) / (time.perf_counter() - t0))
    single = []
    for l in lines[:50]:
        t0 = time.perf_counter()
        embed([l])
        single.append((time.perf_counter() - t0) * 1e3)
    rates.sort()
    single.sort()
    out.update(rate=rates[len(rates) // 2], min=rates[0], max=rates[-1], single_ms=single[len(single) // 2],
               texts=len(lines), batch=args.batch, threads=torch.get_num_threads(), torch=torch.__version__,
               max_rss_mib=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
