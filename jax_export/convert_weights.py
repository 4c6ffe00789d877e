"""Write the ResNet-18 weights of the ImageNet or R3M baseline as the safetensors file idx reads.

Run it where the weights can be had (it needs torch, and timm or r3m), then copy the file over:

    python jax_export/convert_weights.py imagenet weights/resnet18_imagenet.safetensors
    python jax_export/convert_weights.py r3m weights/r3m_resnet18.safetensors [--checkpoint model.pt]

`imagenet` is timm's `resnet18` (pretrained=True), the reference's ImageNet baseline; `r3m` is
`r3m.load_r3m("resnet18")`'s convnet, or the `r3m` state dict of a downloaded R3M checkpoint. The
file holds torchvision's state-dict names as float32; the classifier (`fc.*`) and the batch-norm
counters are dropped.
"""

import argparse

import numpy as np
from safetensors.numpy import save_file


def trunk(state_dict, prefix=""):
    out = {}
    for name, value in state_dict.items():
        if not name.startswith(prefix):
            continue
        name = name[len(prefix) :]
        if name.startswith("fc.") or name.endswith("num_batches_tracked"):
            continue
        out[name] = np.ascontiguousarray(value.detach().cpu().numpy().astype(np.float32))
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("model", choices=["imagenet", "r3m"])
    parser.add_argument("out")
    parser.add_argument("--checkpoint", help="r3m: a downloaded model.pt instead of load_r3m")
    args = parser.parse_args()
    if args.model == "imagenet":
        import timm

        weights = trunk(timm.create_model("resnet18", pretrained=True, num_classes=0).state_dict())
    elif args.checkpoint:
        import torch

        state = torch.load(args.checkpoint, map_location="cpu")["r3m"]
        weights = trunk(state, prefix="module.convnet.")
    else:
        from r3m import load_r3m

        weights = trunk(load_r3m("resnet18").module.convnet.state_dict())
    if "conv1.weight" not in weights or len(weights) != 100:
        raise SystemExit(f"expected the 100 tensors of a ResNet-18 trunk, got {len(weights)}")
    save_file(weights, args.out)
    print(f"wrote {len(weights)} tensors to {args.out}")


if __name__ == "__main__":
    main()
