"""Q3's catalogued mistakes (``MUTANTS``) and independent correct implementations (``ALTERNATIVES``).

Each entry is a ``Mutant`` (``tests/meta/meta_catalogue.py``): the functions of ``solutions/`` it replaces, or the
text edits it makes to them, and the phrase its failing feedback must contain.
"""

from __future__ import annotations

from mutants import Mutant as M

MUTANTS: list[M] = [
    M(
        "q3-nce-mean-over-all-B2",
        "q3",
        "critic",
        "binary NCE as the plain mean over all B^2 logits",
        {
            "binary_nce_loss": """
def binary_nce_loss(logits):
    logits = _check_square_logits(logits)
    B = logits.shape[0]
    eye = torch.eye(B, dtype=torch.bool)
    return torch.where(eye, F.softplus(-logits), F.softplus(logits)).mean()
"""
        },
        cause="average each class separately",
    ),
    M(
        "q3-nce-negatives-summed",
        "q3",
        "critic",
        "negatives summed per row instead of averaged",
        {
            "binary_nce_loss": """
def binary_nce_loss(logits):
    logits = _check_square_logits(logits)
    B = logits.shape[0]
    off = ~torch.eye(B, dtype=torch.bool)
    return F.softplus(-torch.diagonal(logits)).mean() + F.softplus(logits[off]).sum() / B
"""
        },
        cause="average each class separately",
    ),
    M(
        "q3-infonce-over-columns",
        "q3",
        "critic",
        "InfoNCE normalises over the batch's (s, a) (dim 0)",
        {
            "infonce_loss": """
def infonce_loss(logits, logsumexp_penalty=0.0):
    logits = _check_square_logits(logits)
    targets = torch.arange(logits.shape[0])
    return F.cross_entropy(logits.T, targets)
"""
        },
        cause="its positive is column i",
    ),
    M(
        "q3-l2-distance-not-squared",
        "q3",
        "critic",
        "l2 critic uses the distance, not its square",
        {
            "Critic.pairwise": """
def pairwise(self, states, actions, goals):
    if self.parametrisation == "mlp":
        return self._mlp_pairwise(self.encode_state_action(states, actions), self.encode_goal(goals))
    phi, psi = self.phi(states, actions), self.psi(goals)
    if self.parametrisation == "inner_product":
        return phi @ psi.T
    return self.bias - torch.cdist(phi, psi)
""",
            "Critic.forward": """
def forward(self, states, actions, goals):
    if self.parametrisation == "mlp":
        x = torch.cat([self.encode_state_action(states, actions), self.encode_goal(goals)], dim=1)
        return self.net(x).squeeze(-1)
    phi, psi = self.phi(states, actions), self.psi(goals)
    if self.parametrisation == "inner_product":
        return (phi * psi).sum(dim=1)
    return self.bias - ((phi - psi) ** 2).sum(dim=1).sqrt()
""",
        },
        cause="squared distance, not distance",
    ),
    M(
        "q3-nce-detached",
        "q3",
        "critic",
        "loss computed in numpy and wrapped back: no gradient reaches the critic",
        {
            "binary_nce_loss": """
def binary_nce_loss(logits):
    logits = _check_square_logits(logits)
    L = logits.detach().numpy()
    B = L.shape[0]
    off = ~np.eye(B, dtype=bool)
    value = np.logaddexp(0, -np.diag(L)).mean() + np.logaddexp(0, L[off]).mean()
    return torch.tensor(value)
"""
        },
        cause="do not .detach()",
    ),
    M(
        "q3-l2-without-bias",
        "q3",
        "critic",
        "l2 critic without the learned bias b (lecture Eq. 11 as printed)",
        {
            "Critic.pairwise": """
def pairwise(self, states, actions, goals):
    if self.parametrisation == "mlp":
        return self._mlp_pairwise(self.encode_state_action(states, actions), self.encode_goal(goals))
    phi, psi = self.phi(states, actions), self.psi(goals)
    if self.parametrisation == "inner_product":
        return phi @ psi.T
    return -((phi[:, None, :] - psi[None, :, :]) ** 2).sum(-1)
""",
            "Critic.forward": """
def forward(self, states, actions, goals):
    if self.parametrisation == "mlp":
        x = torch.cat([self.encode_state_action(states, actions), self.encode_goal(goals)], dim=1)
        return self.net(x).squeeze(-1)
    phi, psi = self.phi(states, actions), self.psi(goals)
    if self.parametrisation == "inner_product":
        return (phi * psi).sum(dim=1)
    return -((phi - psi) ** 2).sum(dim=1)
""",
        },
        cause="bias",
    ),
    M(
        "q3-step-loss-wrong-goals",
        "q3",
        "critic",
        "contrastive_step_loss scores the pairs against the batch's states instead of their futures",
        {
            "contrastive_step_loss": """
def contrastive_step_loss(critic, states, actions, futures, loss, config):
    logits = critic.pairwise(states, actions, states)
    if loss == "binary_nce":
        return binary_nce_loss(logits), logits
    return infonce_loss(logits, config.logsumexp_penalty), logits
"""
        },
        cause="with the batch's futures",
    ),
    M(
        "q3-step-loss-always-binary",
        "q3",
        "critic",
        "contrastive_step_loss ignores the loss argument (always binary NCE)",
        {
            "contrastive_step_loss": """
def contrastive_step_loss(critic, states, actions, futures, loss, config):
    logits = critic.pairwise(states, actions, futures)
    return binary_nce_loss(logits), logits
"""
        },
        cause="dispatch on the loss argument",
    ),
    M(
        "q3-forward-wrong-axis",
        "q3",
        "critic",
        "forward of the representation critics reduces over the batch axis",
        {
            "Critic.forward": """
def forward(self, states, actions, goals):
    if self.parametrisation == "mlp":
        return self.mlp_logits(states, actions, goals)
    phi, psi = self.phi(states, actions), self.psi(goals)
    if self.parametrisation == "inner_product":
        return (phi * psi).sum(dim=0)
    return self.bias - ((phi - psi) ** 2).sum(dim=0)
"""
        },
        cause="forward scores aligned triples",
    ),
    M(
        "q3-infonce-offset-uniform",
        "q3",
        "critic",
        "infonce_offset averages exp(f) uniformly over goals instead of weighting by m",
        {
            "infonce_offset": """
def infonce_offset(logits, m):
    logits = np.asarray(logits, dtype=np.float64)
    top = logits.max(axis=2, keepdims=True)
    return (top + np.log(np.exp(logits - top).mean(axis=2, keepdims=True)))[:, :, 0]
"""
        },
        cause="weight by m",
    ),
]

ALTERNATIVES: list[M] = [
    M(
        "q3-alt-losses-by-masks",
        "q3",
        "critic",
        "binary NCE with boolean masks and BCE-with-logits; InfoNCE written with logsumexp instead of cross_entropy",
        {
            "binary_nce_loss": """
def binary_nce_loss(logits):
    logits = _check_square_logits(logits)
    B = logits.shape[0]
    eye = torch.eye(B, dtype=torch.bool)
    pos = F.binary_cross_entropy_with_logits(logits[eye], torch.ones(B, dtype=logits.dtype))
    neg = F.binary_cross_entropy_with_logits(logits[~eye], torch.zeros(B * (B - 1), dtype=logits.dtype))
    return pos + neg
""",
            "infonce_loss": """
def infonce_loss(logits, logsumexp_penalty=0.0):
    logits = _check_square_logits(logits)
    lse = torch.logsumexp(logits, dim=1)
    loss = (lse - torch.diagonal(logits)).mean()
    return loss + logsumexp_penalty * ((lse - math.log(logits.shape[0])) ** 2).mean()
""",
            "Critic.pairwise": """
def pairwise(self, states, actions, goals):
    if self.parametrisation == "mlp":
        return self.mlp_pairwise(states, actions, goals)
    phi, psi = self.phi(states, actions), self.psi(goals)
    if self.parametrisation == "inner_product":
        return torch.einsum("id,jd->ij", phi, psi)
    return self.bias - ((phi[:, None, :] - psi[None, :, :]) ** 2).sum(-1)
""",
        },
    ),
]
