import pytest
import torch

from policy.train.losses import paper_loss, ppo_clip_loss, value_loss


def test_paper_loss_eq20_by_hand_and_its_gradient():
    theta = torch.tensor([0.2, -0.1], requires_grad=True)
    log_p = torch.stack([theta[0] * 3.0, theta[1] * 2.0])   # log p(tau_k | theta), K = 2
    J = torch.tensor([10.0, -4.0])
    loss = paper_loss(J, log_p)
    assert loss.item() == pytest.approx(-(10.0 * 0.6 + -4.0 * -0.2))
    loss.backward()
    # d/dtheta of -sum J_k log p_k: -J_k * dlogp_k/dtheta
    torch.testing.assert_close(theta.grad, torch.tensor([-30.0, 8.0]))
    assert paper_loss(J, log_p.detach(), reduction="mean").item() == pytest.approx(loss.item() / 2)
    with pytest.raises(ValueError, match="reduction"):
        paper_loss(J, log_p, reduction="max")


def test_returns_are_constants_in_the_paper_loss():
    J = torch.tensor([3.0], requires_grad=True)
    paper_loss(J, torch.tensor([-1.0], requires_grad=True)).backward()
    assert J.grad is None


def test_ppo_clip_by_hand():
    old = torch.log(torch.tensor([0.5, 0.5]))
    new = torch.log(torch.tensor([0.9, 0.1]))   # ratios 1.8 and 0.2
    adv = torch.tensor([1.0, -1.0])
    # positive A: min(1.8, 1.2) * 1 = 1.2; negative A: min(0.2 * -1, 0.8 * -1) = -0.8
    assert ppo_clip_loss(new, old, adv, 0.2).item() == pytest.approx(-(1.2 - 0.8) / 2)
    assert value_loss(torch.tensor([1.0, 3.0]), torch.tensor([0.0, 0.0])).item() == pytest.approx(2.5)
