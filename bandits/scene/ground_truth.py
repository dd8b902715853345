"""Best-fit ground truth Theta*_k per site: softmax regression with optax Adam on an 80/20 split.

For site k with training pixels (x_i, y_i), Theta*_k minimises the mean
cross-entropy (no penalty, as in the paper's PyTorch fit)

    L(Theta) = -(1/n) sum_i log softmax([x_i, 1] @ Theta)_{y_i}

by minibatch Adam from Theta = 0 (``batch_size`` training pixels drawn with
replacement per step, as a PyTorch ``DataLoader`` would feed it), all sites at
once (``jax.vmap`` over padded pixel pools). Without a penalty the bias of a class absent from a
site keeps falling for as long as Adam runs (the paper's Fig. 9 shows biases
near -20); how far it gets depends on ``n_steps`` and ``learning_rate``, and
the class is never predicted at that site either way.
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from models.layout import augment


class SoftmaxFit(NamedTuple):
    """Per-site softmax-regression fit.

    Attributes
    ----------
    theta : ndarray, (K, C + 1, F)
    train_accuracy, test_accuracy : ndarray, (K,)
    confusion : ndarray of int, (K, F, F)
        Test-set counts, rows the true class, columns the predicted one.
    loss : ndarray, (K, n_steps)
        Minibatch training loss per Adam step.
    """

    theta: np.ndarray
    train_accuracy: np.ndarray
    test_accuracy: np.ndarray
    confusion: np.ndarray
    loss: np.ndarray


def train_test_split(n_pixels, n_max: int, *, train_fraction: float = 0.8, seed: int = 0) -> np.ndarray:
    """Boolean ``(K, n_max)`` training mask: a seeded random ``train_fraction`` of each site's pixels."""
    n_pixels = np.asarray(n_pixels)
    mask = np.zeros((n_pixels.size, n_max), bool)
    for k, n in enumerate(n_pixels):
        order = np.random.default_rng([seed, k]).permutation(int(n))
        mask[k, order[: int(round(train_fraction * n))]] = True
    return mask


def _fit_site(key, contexts, labels, train_index, n_train, n_classes, n_steps, batch_size, learning_rate):
    x1 = augment(contexts)

    def loss_fn(theta, rows):
        logp = jax.nn.log_softmax(x1[rows] @ theta, axis=-1)
        return -jnp.mean(jnp.take_along_axis(logp, labels[rows][:, None], axis=-1))

    optimizer = optax.adam(learning_rate)
    theta0 = jnp.zeros((contexts.shape[-1] + 1, n_classes), contexts.dtype)

    def step(carry, step_key):
        theta, opt_state = carry
        u = jax.random.uniform(step_key, (batch_size,))
        rows = train_index[jnp.minimum(jnp.floor(u * n_train).astype(jnp.int32), n_train - 1)]
        loss, grad = jax.value_and_grad(loss_fn)(theta, rows)
        updates, opt_state = optimizer.update(grad, opt_state, theta)
        return (optax.apply_updates(theta, updates), opt_state), loss

    keys = jax.random.split(key, n_steps)
    (theta, _), losses = jax.lax.scan(step, (theta0, optimizer.init(theta0)), keys)
    return theta, losses


def fit_softmax_regression(
    contexts,
    labels,
    n_pixels,
    n_classes: int,
    *,
    train_fraction: float = 0.8,
    n_steps: int = 4000,
    batch_size: int = 1024,
    learning_rate: float = 0.05,
    seed: int = 0,
) -> SoftmaxFit:
    """Fit Theta*_k for every site (see the module docstring).

    Parameters
    ----------
    contexts : array_like, (K, P, C)
        Padded context pools; rows ``>= n_pixels[k]`` are ignored.
    labels : array_like of int, (K, P)
        Class indices 0..F-1.
    n_pixels : array_like of int, (K,)
    n_classes : int
        F.
    """
    contexts = np.asarray(contexts, float)
    labels = np.asarray(labels, np.int32)
    n_pixels = np.asarray(n_pixels)
    k, p, _ = contexts.shape
    present = np.arange(p)[None, :] < n_pixels[:, None]
    if np.any((labels[present] < 0) | (labels[present] >= n_classes)):
        raise ValueError(f"labels of valid pixels must lie in 0..{n_classes - 1}")
    train = train_test_split(n_pixels, p, train_fraction=train_fraction, seed=seed)
    test = present & ~train
    n_train = train.sum(axis=1)
    train_index = np.zeros((k, int(n_train.max())), np.int32)
    for i in range(k):
        train_index[i, : n_train[i]] = np.flatnonzero(train[i])
    fit = jax.jit(jax.vmap(_fit_site, in_axes=(0, 0, 0, 0, 0, None, None, None, None)), static_argnums=(5, 6, 7))
    theta, losses = fit(
        jax.random.split(jax.random.key(seed), k),
        jnp.asarray(contexts),
        jnp.asarray(np.maximum(labels, 0)),
        jnp.asarray(train_index),
        jnp.asarray(n_train, jnp.int32),
        n_classes,
        n_steps,
        batch_size,
        learning_rate,
    )
    theta = np.asarray(theta)
    predicted = np.argmax(np.einsum("kpc,kcf->kpf", np.asarray(augment(contexts)), theta), axis=-1)
    correct = predicted == labels
    confusion = np.zeros((k, n_classes, n_classes), np.int64)
    for i in range(k):
        np.add.at(confusion[i], (labels[i][test[i]], predicted[i][test[i]]), 1)
    return SoftmaxFit(
        theta,
        (correct & train).sum(1) / train.sum(1),
        (correct & test).sum(1) / np.maximum(test.sum(1), 1),
        confusion,
        np.asarray(losses),
    )
