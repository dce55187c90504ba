# The paper's prompt table (Table "Task-Prompt Pairs"). `seen: true` marks the 7 tasks
# whose demos adapt the video models (asterisk in the paper); `eval: true` the 9 of the
# visual-planning / policy-supervision tables. Every component reads prompts from here.
metaworld:
  identifier: "a [D] robot arm"
  tasks:
    assembly:        {in_domain: "assembly",        animatediff: "a robot arm placing a ring over a peg", seen: true,  eval: false}
    dial-turn:       {in_domain: "dial turn",       animatediff: "a robot arm turning a dial", seen: true, eval: false}
    reach:           {in_domain: "reach",           animatediff: "a robot arm reaching a red sphere", seen: true, eval: false}
    peg-unplug-side: {in_domain: "peg unplug side", animatediff: "a robot arm unplugging a gray peg", seen: true, eval: false}
    lever-pull:      {in_domain: "lever pull",      animatediff: "a robot arm pulling a lever", seen: true, eval: false}
    coffee-push:     {in_domain: "coffee push",     animatediff: "a robot arm pushing a white cup towards a coffee machine", seen: true, eval: true}
    door-close:      {in_domain: "door close",      animatediff: "a robot arm closing a door", seen: true, eval: true}
    door-open:       {in_domain: "door open",       animatediff: "a robot arm opening a door", seen: false, eval: true}
    window-close:    {in_domain: "window close",    animatediff: "a robot arm closing a window", seen: false, eval: true}
    window-open:     {in_domain: "window open",     animatediff: "a robot arm opening a window", seen: false, eval: true}
    drawer-close:    {in_domain: "drawer close",    animatediff: "a robot arm closing a drawer", seen: false, eval: true}
    drawer-open:     {in_domain: "drawer open",     animatediff: "a robot arm open a drawer", seen: false, eval: true}
    soccer:          {in_domain: "soccer",          animatediff: "a robot arm pushing a soccer ball into the net", seen: false, eval: true}
    button-press:    {in_domain: "button press",    animatediff: "a robot arm pushing a button", seen: false, eval: true}
dmc:
  tasks:
    dog-walk:        {in_domain: "a dog walking", animatediff: "a dog walking", identifier: "a [D] dog", seen: true, eval: true}
    humanoid-walk:   {in_domain: "a humanoid walking", animatediff: "an action figure walking", identifier: "a [D] action figure", seen: true, eval: true}
    # novel behaviour named in the paper (Fig. "a dog jumping"): no ground-truth reward, dog env
    dog-jumping:     {in_domain: "a dog jumping", animatediff: "a dog jumping", identifier: "a [D] dog", seen: false, eval: false}
