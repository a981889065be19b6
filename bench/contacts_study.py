"""The contacts study of `contour-net evaluate --experiment contacts` for any model on any held-out set.

    .venv/bin/python bench/contacts_study.py --model search_recovery --data data/ds3r_1000_s7.npz

Accuracy after 5 .. 35 contacts, the calibration error and the early decisions, as the
evaluate verb prints them for the shipped default model (without its whole-scan comparison).
"""
import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from contour_net.recognition.classifier import ShapeModel  # noqa: E402
from contour_net.experiments.dataset import Dataset  # noqa: E402
from contour_net.experiments.decision_study import contacts_lines, contacts_study  # noqa: E402
from contour_net.recognition.models import model_path  # noqa: E402


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--model', default='default', help='a packaged model name or a model file')
    parser.add_argument('--data', required=True, help='held-out scans (contour-net dataset)')
    args = parser.parse_args()
    model = ShapeModel.load(model_path(args.model))
    test = Dataset.load(args.data)
    print(f'{model_path(args.model)} on {len(test.labels)} scans of {args.data}')
    print('\n'.join(contacts_lines(contacts_study(model, test))))


if __name__ == '__main__':
    main()
